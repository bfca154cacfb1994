//! The paper's claims C1–C4 judged on a sweep's runs, by the three-valued rule of `stats`,
//! which the report states before any result.

use super::report::{By, Task};
use super::run_files::RunResult;
use super::stats::{Better, Comparison, Rule, compare, summary, welch};
use super::tables::{decimals, ks, pm, values};
use super::timing::minutes;
use std::fmt::Write as _;

/// A claim's verdict.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    Holds,
    DoesNotHold,
    Inconclusive,
    /// The sweep lacks the runs it needs (named).
    NotTested(String),
}

impl Verdict {
    /// The verdict in plain words, for tables.
    pub fn short(&self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::DoesNotHold => "does not hold",
            Verdict::Inconclusive => "inconclusive",
            Verdict::NotTested(_) => "not tested",
        }
    }

    fn word(&self) -> String {
        match self {
            Verdict::Holds => "**holds**".into(),
            Verdict::DoesNotHold => "**does not hold**".into(),
            Verdict::Inconclusive => "**inconclusive**".into(),
            Verdict::NotTested(needs) => format!("**not tested** (needs {needs})"),
        }
    }
}

/// The rules, printed before the results.
pub fn rule(task: Task) -> String {
    let dir = match task.better {
        Better::Lower => "higher",
        Better::Higher => "lower",
    };
    format!(
        "## Verdict rules (fixed before any result was seen)\n\n\
Each comparison takes the final `{m}` of every seed of two (variant, k) cells, X against Y, with a margin of {pct:.0} % of Y's mean.\n\n\
- X is **not worse** than Y when the 95 % Welch confidence interval of the difference X − Y lies entirely on the good side of the margin.\n\
- X is **worse** than Y, under the **symmetric rule (primary)**, when that interval lies entirely beyond the margin ({dir}); under the **one-sided rule** of the first grids, when X's mean is beyond the margin **and** a one-sided Welch t-test of \"X is worse than Y\" gives p < 0.05. The one-sided test is the weaker one: it can say worse while the interval of the difference still reaches back past the margin, or past 0.\n\
- Anything else is **inconclusive**: too few seeds or too much spread to tell (one seed is always inconclusive).\n\n\
The symmetric rule is primary: it was fixed before any result of the adaptive grids existed, and asks of \"worse\" what both rules ask of \"not worse\". Every claim gets a verdict under both, so a reader sees which verdicts hang on the choice. Each claim then **holds**, **does not hold** or is **inconclusive**:\n\n\
- **C1** NerveNet degrades at low k while the method does not: holds when nervenet at the smallest k is worse than nervenet at the largest k and individual at the smallest k is not worse than individual at the largest k; does not hold when nervenet is not worse there, or individual is worse.\n\
- **C2** Linear heads match MLP heads: holds when individual (linear A_u) is not worse than individual-mlp-head at every k; does not hold when it is worse at some k.\n\
- **C3** Fewer parameters: k* is the smallest k at which individual is not worse than individual at the largest k (the largest k when none is); holds when individual at k* has fewer policy parameters (`policy_total`, exact counts, no statistics) than both mlp and nervenet at the largest k, as the paper's tables set them. A third line reads the counts the paper's way: the method's heads A_u alone against each opponent's `policy_total`, the only reading that gives back the paper's percentages.\n\
- **C4** Faster: the same k* and opponents, on wall minutes per 1M steps of the runs with a quiet machine, with margin 0: holds when each opponent is worse (slower) than individual at k*; does not hold when one is not worse (its whole interval faster).\n\n",
        m = task.mkey,
        pct = 100.0 * task.margin,
    )
}

fn cell<'a>(by: &'a By, v: &str, k: u64) -> Option<&'a [&'a RunResult]> {
    by.get(&(v.to_string(), k)).map(Vec::as_slice)
}

/// The final metric of every seed of one (variant, k) cell.
fn cell_values(by: &By, v: &str, k: u64, task: Task) -> Option<Vec<f64>> {
    cell(by, v, k).map(|rs| values(rs, task))
}

/// "nervenet k=2 (0.041 ± 0.010) is worse than nervenet k=64 (0.010 ± 0.002; p = 0.003)".
fn judged(
    x: (&str, u64, &[f64]),
    y: (&str, u64, &[f64]),
    (task, rule): (Task, Rule),
    d: usize,
) -> (Comparison, String) {
    let (c, p) = compare(x.2, y.2, task.better, task.margin, rule);
    let word = match c {
        Comparison::Worse => "is worse than",
        Comparison::NotWorse => "is not worse than",
        Comparison::Inconclusive => "is not distinguishable from",
    };
    let diff = welch(x.2, y.2).map_or(String::new(), |w| {
        format!("; difference [{:.d$}, {:.d$}]", w.lo, w.hi)
    });
    let p = p.map_or(String::new(), |p| format!("; p = {p:.3}"));
    let text = format!(
        "{} k={} ({}) {word} {} k={} ({}{diff}{p})",
        x.0,
        x.1,
        pm(&summary(x.2), d),
        y.0,
        y.1,
        pm(&summary(y.2), d)
    );
    (c, text)
}

/// The report's claims section: C1–C4, each with its verdict under each rule (the primary
/// first), numbers and figure.
pub fn section(by: &By, task: Task, paper_pct: Option<f64>) -> String {
    let mut s = String::from("## The paper's claims on our numbers\n\n");
    let judged: Vec<Vec<Claim>> = Rule::ALL
        .iter()
        .map(|rule| claims(by, task, *rule, paper_pct))
        .collect();
    for i in 0..judged[0].len() {
        for (rule, all) in Rule::ALL.iter().zip(&judged) {
            let Some((name, verdict, why, figure)) = all.get(i) else {
                continue;
            };
            let why = if why.is_empty() {
                String::new()
            } else {
                format!(" {why}.")
            };
            let label = match name.split_once(" | ") {
                Some((name, accounting)) => format!("**{name}** ({}; {accounting})", rule.label()),
                None => format!("**{name}** ({})", rule.label()),
            };
            let _ = writeln!(s, "- {label}: {}.{why} Shown by {figure}.", verdict.word());
        }
    }
    s.push_str(&same_k(by, task));
    s
}

/// Each claim's verdict under each rule, for the cross-schedule table: (claim, rule, verdict).
pub fn verdicts(by: &By, task: Task) -> Vec<(String, Rule, Verdict)> {
    Rule::ALL
        .iter()
        .flat_map(|rule| {
            claims(by, task, *rule, None)
                .into_iter()
                .map(move |(name, v, _, _)| (name.to_string(), *rule, v))
        })
        .collect()
}

/// Beside the verdicts: each opponent against individual at the same k, the comparison the
/// paper's figures draw. It was added after the pr2 grid's results were seen, so the report
/// says it decides no claim.
fn same_k(by: &By, task: Task) -> String {
    let d = decimals(task);
    let val = |v: &str, k: u64| cell_values(by, v, k, task);
    let lines: Vec<String> = ks(by)
        .into_iter()
        .flat_map(|k| {
            ["nervenet", "mlp"].into_iter().filter_map(move |v| {
                let (theirs, mine) = (val(v, k)?, val("individual", k)?);
                let rule = (task, Rule::Symmetric);
                Some(judged((v, k, &theirs), ("individual", k, &mine), rule, d).1)
            })
        })
        .collect();
    if lines.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n### Beside the verdicts: nervenet and mlp against individual at the same k\n\n\
Added after the first grid's results were seen, so it decides no claim; the primary (symmetric) rule and the same margin.\n\n",
    );
    for l in lines {
        let _ = writeln!(s, "- {l}.");
    }
    s
}

type Claim = (&'static str, Verdict, String, &'static str);

/// The claims under `rule`. C3 comes twice: by `policy_total`, then (named `C3 … | paper's
/// accounting …`) by the method's heads alone, beside the paper's percentage `paper_pct`.
pub fn claims(by: &By, task: Task, rule: Rule, paper_pct: Option<f64>) -> Vec<Claim> {
    let tr = (task, rule);
    let ks = ks(by);
    let (kmax, kmin) = (
        ks.first().copied().unwrap_or(0),
        ks.last().copied().unwrap_or(0),
    );
    let d = decimals(task);
    let val = |v: &str, k: u64| cell_values(by, v, k, task);
    let mut out = Vec::new();
    // C1.
    let c1 = "C1 NerveNet degrades at low k while the method does not";
    let fig1 = "`final-vs-k.png`, `curves-nervenet.png` and `curves-individual.png`";
    match (
        val("nervenet", kmin),
        val("nervenet", kmax),
        val("individual", kmin),
        val("individual", kmax),
    ) {
        (Some(n0), Some(n1), Some(i0), Some(i1)) if kmin != kmax => {
            let (a, ta) = judged(("nervenet", kmin, &n0), ("nervenet", kmax, &n1), tr, d);
            let (b, tb) = judged(("individual", kmin, &i0), ("individual", kmax, &i1), tr, d);
            let v = match (a, b) {
                (Comparison::Worse, Comparison::NotWorse) => Verdict::Holds,
                (Comparison::NotWorse, _) | (_, Comparison::Worse) => Verdict::DoesNotHold,
                _ => Verdict::Inconclusive,
            };
            out.push((c1, v, format!("{ta}; {tb}"), fig1));
        }
        _ => out.push((
            c1,
            Verdict::NotTested(format!("nervenet and individual at k={kmin} and k={kmax}")),
            String::new(),
            fig1,
        )),
    }
    // C2.
    let c2 = "C2 Linear heads match MLP heads";
    let fig2 = "`heads.png` and `final-vs-k.png`";
    let pairs: Vec<(Comparison, String)> = ks
        .iter()
        .filter_map(|k| {
            let (l, h) = (val("individual", *k)?, val("individual-mlp-head", *k)?);
            Some(judged(
                ("individual", *k, &l),
                ("individual-mlp-head", *k, &h),
                tr,
                d,
            ))
        })
        .collect();
    if pairs.is_empty() {
        out.push((
            c2,
            Verdict::NotTested("individual and individual-mlp-head at one k".into()),
            String::new(),
            fig2,
        ));
    } else {
        let v = if pairs.iter().any(|(c, _)| *c == Comparison::Worse) {
            Verdict::DoesNotHold
        } else if pairs.iter().all(|(c, _)| *c == Comparison::NotWorse) {
            Verdict::Holds
        } else {
            Verdict::Inconclusive
        };
        let why: Vec<String> = pairs.into_iter().map(|(_, t)| t).collect();
        out.push((c2, v, why.join("; "), fig2));
    }
    out.extend(cost_claims(by, tr, kmax, &ks, paper_pct));
    out
}

/// The claims `names`, each not tested for want of `needs`.
fn not_tested(names: &[&'static str], needs: &str, fig: &'static str) -> Vec<Claim> {
    names
        .iter()
        .map(|&name| {
            (
                name,
                Verdict::NotTested(needs.to_string()),
                String::new(),
                fig,
            )
        })
        .collect()
}

/// C3 (both accountings) and C4: individual at k* against mlp and nervenet at the largest k.
fn cost_claims(
    by: &By,
    (task, rule): (Task, Rule),
    kmax: u64,
    ks: &[u64],
    paper_pct: Option<f64>,
) -> Vec<Claim> {
    let (c3, c4) = ("C3 Far fewer parameters", "C4 Trains faster");
    let c3_paper = "C3 Far fewer parameters | paper's accounting: the method's heads A_u alone";
    let fig = "the paper's table above";
    let Some(top) = cell_values(by, "individual", kmax, task) else {
        return not_tested(&[c3, c3_paper, c4], &format!("individual at k={kmax}"), fig);
    };
    let kstar = ks
        .iter()
        .rev()
        .copied()
        .find(|k| {
            cell(by, "individual", *k).is_some_and(|rs| {
                compare(&values(rs, task), &top, task.better, task.margin, rule).0
                    == Comparison::NotWorse
            })
        })
        .unwrap_or(kmax);
    let Some(ind) = cell(by, "individual", kstar) else {
        return Vec::new();
    };
    let opponents: Vec<(&str, &[&RunResult])> = ["mlp", "nervenet"]
        .into_iter()
        .filter_map(|v| Some((v, cell(by, v, kmax)?)))
        .collect();
    let basis =
        format!("k* = {kstar}, the smallest k at which individual is not worse than at k={kmax}");
    if opponents.is_empty() {
        return not_tested(
            &[c3, c3_paper, c4],
            &format!("mlp or nervenet at k={kmax}"),
            fig,
        );
    }
    // C3: exact counts.
    let n = ind[0].params.policy_total;
    let fewer = opponents
        .iter()
        .all(|(_, rs)| n < rs[0].params.policy_total);
    let counts: Vec<String> = opponents
        .iter()
        .map(|(v, rs)| format!("{v} k={kmax}: {}", rs[0].params.policy_total))
        .collect();
    let v3 = if fewer {
        Verdict::Holds
    } else {
        Verdict::DoesNotHold
    };
    let mut out = vec![(
        c3,
        v3,
        format!(
            "{basis}; individual k={kstar}: {n} policy parameters against {}",
            counts.join(", ")
        ),
        fig,
    )];
    out.push(heads_alone(
        c3_paper, ind[0], kstar, &opponents, kmax, paper_pct,
    ));
    let (v4, why) = faster(ind, kstar, &opponents, kmax, rule);
    out.push((
        c4,
        v4,
        format!("{basis}; wall minutes per 1M steps: {why}"),
        fig,
    ));
    out
}

/// C3 read the paper's way: the heads of individual at k* against each opponent's
/// `policy_total`, with the reduction in per cent beside the paper's.
fn heads_alone(
    name: &'static str,
    ind: &RunResult,
    kstar: u64,
    opponents: &[(&str, &[&RunResult])],
    kmax: u64,
    paper_pct: Option<f64>,
) -> Claim {
    let n = ind.params.heads;
    let parts: Vec<String> = opponents
        .iter()
        .map(|(v, rs)| {
            let theirs = rs[0].params.policy_total;
            let pct = 100.0 * (1.0 - n as f64 / theirs as f64);
            format!("{v} k={kmax}: {theirs} ({pct:.2} % fewer)")
        })
        .collect();
    let fewer = opponents
        .iter()
        .all(|(_, rs)| n < rs[0].params.policy_total);
    let paper = paper_pct.map_or(String::new(), |p| format!("; the paper: {p:.2} % fewer"));
    let v = if fewer {
        Verdict::Holds
    } else {
        Verdict::DoesNotHold
    };
    let why = format!(
        "individual k={kstar}: {n} head parameters against {}{paper}",
        parts.join(", ")
    );
    (name, v, why, "the paper's table above")
}

/// C4: wall minutes per 1M steps of the quiet runs of individual at `kstar` (`ind`) against
/// each opponent at `kmax`, with margin 0.
fn faster(
    ind: &[&RunResult],
    kstar: u64,
    opponents: &[(&str, &[&RunResult])],
    kmax: u64,
    rule: Rule,
) -> (Verdict, String) {
    let mine = minutes(ind, |r| r.wall_s);
    let time = Task {
        mkey: "wall minutes per 1M steps",
        better: Better::Lower,
        margin: 0.0,
    };
    let parts: Vec<(Comparison, String)> = opponents
        .iter()
        .map(|(v, rs)| {
            let theirs = minutes(rs, |r| r.wall_s);
            if theirs.is_empty() || mine.is_empty() {
                let n = |rs: &[&RunResult], xs: &[f64]| format!("{} of {}", xs.len(), rs.len());
                let why = format!(
                    "{v} k={kmax} against individual k={kstar}: too few runs on a quiet machine ({} and {})",
                    n(rs, &theirs),
                    n(ind, &mine)
                );
                return (Comparison::Inconclusive, why);
            }
            judged((v, kmax, &theirs), ("individual", kstar, &mine), (time, rule), 1)
        })
        .collect();
    let v = if parts.iter().any(|(c, _)| *c == Comparison::NotWorse) {
        Verdict::DoesNotHold
    } else if parts.iter().all(|(c, _)| *c == Comparison::Worse) {
        Verdict::Holds
    } else {
        Verdict::Inconclusive
    };
    let why: Vec<String> = parts.into_iter().map(|(_, t)| t).collect();
    (v, why.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::by_cell;
    use crate::run_files::sample;
    use std::collections::BTreeMap;

    /// Three seeds of each (variant, k, distances), all 60 s.
    fn sweep(cells: &[(&str, u64, [f64; 3])]) -> Vec<RunResult> {
        cells
            .iter()
            .flat_map(|(v, k, xs)| {
                xs.iter()
                    .enumerate()
                    .map(|(i, x)| sample(v, *k, i as u64 + 1, *x, 60.0))
            })
            .collect()
    }

    fn verdicts(runs: &[RunResult]) -> Vec<Verdict> {
        claims(&by_cell(runs), Task::of("pr2"), Rule::OneSided, Some(99.67))
            .into_iter()
            .map(|c| c.1)
            .collect()
    }

    #[test]
    fn c1_takes_each_of_its_three_values() {
        let tight = [0.010, 0.0101, 0.0099];
        let far = [0.040, 0.041, 0.039];
        let wide = [0.002, 0.05, 0.02];
        let c1 = |n2, i2| {
            verdicts(&sweep(&[
                ("nervenet", 64, tight),
                ("nervenet", 2, n2),
                ("individual", 64, tight),
                ("individual", 2, i2),
            ]))[0]
                .clone()
        };
        assert_eq!(c1(far, tight), Verdict::Holds);
        assert_eq!(c1(tight, tight), Verdict::DoesNotHold);
        assert_eq!(c1(far, far), Verdict::DoesNotHold);
        assert_eq!(c1(wide, tight), Verdict::Inconclusive);
    }

    #[test]
    fn the_same_k_comparison_names_the_worse_opponent() {
        let tight = [0.010, 0.0101, 0.0099];
        let far = [0.040, 0.041, 0.039];
        let runs = sweep(&[
            ("nervenet", 2, far),
            ("individual", 2, tight),
            ("mlp", 2, tight),
        ]);
        let s = same_k(&by_cell(&runs), Task::of("pr2"));
        assert!(s.contains("decides no claim"), "{s}");
        assert!(
            s.contains("- nervenet k=2 (") && s.contains(") is worse than individual k=2 ("),
            "{s}"
        );
        assert!(s.contains("- mlp k=2 ("), "{s}");
        assert!(s.contains(") is not worse than individual k=2 ("), "{s}");
        assert!(same_k(&BTreeMap::new(), Task::of("pr2")).is_empty());
    }

    #[test]
    fn every_claim_has_a_line_per_rule_and_c3_one_more_per_accounting() {
        let tight = [0.010, 0.0101, 0.0099];
        let runs = sweep(&[
            ("nervenet", 64, tight),
            ("nervenet", 2, tight),
            ("individual", 64, tight),
            ("individual", 2, tight),
            ("individual-mlp-head", 64, tight),
            ("individual-mlp-head", 2, tight),
            ("mlp", 64, tight),
        ]);
        let s = section(&by_cell(&runs), Task::of("pr2"), Some(99.67));
        for c in ["C1", "C2", "C4"] {
            assert_eq!(s.matches(&format!("- **{c} ")).count(), 2, "{c}: {s}");
        }
        assert_eq!(s.matches("- **C3 ").count(), 4, "{s}");
        assert!(s.contains("(symmetric rule, primary): **"), "{s}");
        assert!(s.contains("(one-sided rule): **"), "{s}");
        assert!(
            s.contains("(symmetric rule, primary; paper's accounting: the method's heads A_u alone): **holds**"),
            "{s}"
        );
        assert!(s.contains("the paper: 99.67 % fewer"), "{s}");
    }

    #[test]
    fn a_claim_not_tested_reads_as_one_sentence() {
        let tight = [0.010, 0.0101, 0.0099];
        let runs = sweep(&[("nervenet", 64, tight), ("individual", 64, tight)]);
        let s = section(&by_cell(&runs), Task::of("pr2"), Some(99.67));
        assert!(
            s.contains(
                "**not tested** (needs individual and individual-mlp-head at one k). Shown by"
            ),
            "{s}"
        );
        assert!(!s.contains(". ."), "{s}");
    }

    #[test]
    fn c2_needs_every_k_and_c3_c4_use_the_smallest_k_that_still_learns() {
        let tight = [0.010, 0.0101, 0.0099];
        let far = [0.040, 0.041, 0.039];
        let v = verdicts(&sweep(&[
            ("individual", 64, tight),
            ("individual", 4, tight),
            ("individual", 2, far),
            ("individual-mlp-head", 64, tight),
            ("individual-mlp-head", 4, tight),
            ("mlp", 64, tight),
        ]));
        assert_eq!(v[1], Verdict::Holds, "C2");
        // sample() counts 60·k policy parameters: individual k*=4 has 240 against mlp's 3840.
        assert_eq!(v[2], Verdict::Holds, "C3");
        // The heads alone (10·k) against mlp's whole policy: fewer too.
        assert_eq!(v[3], Verdict::Holds, "C3, the paper's accounting");
        // Identical times: neither is slower, nor entirely faster.
        assert_eq!(v[4], Verdict::Inconclusive, "C4");
        // Without nervenet at two ks C1 is not tested, and says what it needs.
        assert!(
            matches!(&v[0], Verdict::NotTested(n) if n.contains("nervenet")),
            "{:?}",
            v[0]
        );
    }
}
