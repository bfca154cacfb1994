//! Statistics over seeds: Student-t confidence intervals, Welch's test, and the three-valued
//! verdict rule of the sweep reports.
//!
//! The rules are fixed here, before any result is seen, and the report prints them. Both
//! say **not worse** when the 95 % Welch confidence interval of the difference X − Y lies
//! entirely on the good side of the margin, and **inconclusive** for anything that is neither.
//! They differ in **worse**:
//! - [`Rule::Symmetric`] (primary since the adaptive grids): the whole 95 % interval lies
//!   beyond the margin, the mirror of "not worse";
//! - [`Rule::OneSided`] (the rule of the first grids): X's mean is worse than Y's by more than
//!   the margin, and a one-sided Welch test of "X is worse than Y" gives p < 0.05, a weaker
//!   test than its "not worse".

/// Two-sided confidence level of every interval.
pub const LEVEL: f64 = 0.95;
/// One-sided significance of the "worse" test.
pub const ALPHA: f64 = 0.05;

/// Mean, sample standard deviation, count and the 95 % Student-t half-width of a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    pub mean: f64,
    pub sd: f64,
    pub n: usize,
    /// Half-width of the 95 % interval (NaN for fewer than 2 values).
    pub half_width: f64,
}

pub fn summary(xs: &[f64]) -> Summary {
    let n = xs.len();
    let mean = xs.iter().sum::<f64>() / n as f64;
    let sd = if n > 1 {
        (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        f64::NAN
    };
    let half_width = if n > 1 {
        t_quantile(1.0 - (1.0 - LEVEL) / 2.0, (n - 1) as f64) * sd / (n as f64).sqrt()
    } else {
        f64::NAN
    };
    Summary {
        mean,
        sd,
        n,
        half_width,
    }
}

/// Welch's comparison of two samples: the difference of means `a − b`, its 95 % interval and
/// the Welch–Satterthwaite degrees of freedom.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Welch {
    pub diff: f64,
    pub lo: f64,
    pub hi: f64,
    pub df: f64,
    /// Standard error of the difference.
    pub se: f64,
}

pub fn welch(a: &[f64], b: &[f64]) -> Option<Welch> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (sa, sb) = (summary(a), summary(b));
    let (va, vb) = (sa.sd.powi(2) / sa.n as f64, sb.sd.powi(2) / sb.n as f64);
    let se = (va + vb).sqrt();
    let diff = sa.mean - sb.mean;
    let df = if se > 0.0 {
        (va + vb).powi(2) / (va.powi(2) / (sa.n - 1) as f64 + vb.powi(2) / (sb.n - 1) as f64)
    } else {
        (sa.n + sb.n - 2) as f64
    };
    let h = t_quantile(1.0 - (1.0 - LEVEL) / 2.0, df) * se;
    Some(Welch {
        diff,
        lo: diff - h,
        hi: diff + h,
        df,
        se,
    })
}

/// Which way a metric improves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Better {
    Lower,
    Higher,
}

/// The outcome of comparing X against Y under the rule of this module.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Comparison {
    Worse,
    NotWorse,
    Inconclusive,
}

/// Which rule says "worse" (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    Symmetric,
    OneSided,
}

impl Rule {
    /// Both, the primary first.
    pub const ALL: [Rule; 2] = [Rule::Symmetric, Rule::OneSided];

    /// How a verdict line names its rule.
    pub fn label(self) -> &'static str {
        match self {
            Rule::Symmetric => "symmetric rule, primary",
            Rule::OneSided => "one-sided rule",
        }
    }
}

/// Compares X (`x`, one value per seed) against Y (`y`) with a relative `margin` (0.25 means
/// "25 % worse than Y's mean") under `rule`. Also returns the one-sided p-value of "X is
/// worse".
pub fn compare(
    x: &[f64],
    y: &[f64],
    better: Better,
    margin: f64,
    rule: Rule,
) -> (Comparison, Option<f64>) {
    let Some(w) = welch(x, y) else {
        return (Comparison::Inconclusive, None);
    };
    let ym = summary(y).mean;
    let m = margin * ym.abs();
    // Orient so that a positive difference is X being worse; [lo, hi] is its interval.
    let (d, lo, hi) = match better {
        Better::Lower => (w.diff, w.lo, w.hi),
        Better::Higher => (-w.diff, -w.hi, -w.lo),
    };
    let p = if w.se > 0.0 {
        1.0 - t_cdf(d / w.se, w.df)
    } else if d > 0.0 {
        0.0
    } else {
        1.0
    };
    let worse = match rule {
        Rule::Symmetric => lo > m,
        Rule::OneSided => d > m && p < ALPHA,
    };
    let verdict = if worse {
        Comparison::Worse
    } else if hi < m {
        Comparison::NotWorse
    } else {
        Comparison::Inconclusive
    };
    (verdict, Some(p))
}

/// The Student-t CDF with `df` degrees of freedom.
pub fn t_cdf(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() {
        return f64::NAN;
    }
    let x = df / (df + t * t);
    let tail = 0.5 * reg_inc_beta(df / 2.0, 0.5, x);
    if t > 0.0 { 1.0 - tail } else { tail }
}

/// The `p`-quantile of the Student-t distribution, by bisection on [`t_cdf`].
pub fn t_quantile(p: f64, df: f64) -> f64 {
    let (mut lo, mut hi) = (-1e3, 1e3);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The regularised incomplete beta function I_x(a, b) (continued fraction, Numerical Recipes).
fn reg_inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_fraction(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_fraction(b, a, 1.0 - x) / b
    }
}

fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    d = if d.abs() < TINY { TINY } else { d };
    d = 1.0 / d;
    let mut h = d;
    for m in 1..300 {
        let m = m as f64;
        let m2 = 2.0 * m;
        for aa in [
            m * (b - m) * x / ((qam + m2) * (a + m2)),
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
        ] {
            d = 1.0 + aa * d;
            d = if d.abs() < TINY { TINY } else { d };
            c = 1.0 + aa / c;
            c = if c.abs() < TINY { TINY } else { c };
            d = 1.0 / d;
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s = G[1..]
        .iter()
        .enumerate()
        .fold(G[0], |s, (i, g)| s + g / (x + i as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() < tol, "{a} vs {b}");
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95 % critical values (any statistics table).
        close(t_quantile(0.975, 1.0), 12.7062, 1e-3);
        close(t_quantile(0.975, 2.0), 4.3027, 1e-4);
        close(t_quantile(0.975, 4.0), 2.7764, 1e-4);
        close(t_quantile(0.975, 30.0), 2.0423, 1e-4);
        close(t_cdf(0.0, 3.0), 0.5, 1e-12);
        close(t_cdf(1.533_206, 4.0), 0.9, 1e-5);
    }

    #[test]
    fn a_sample_interval_is_the_t_interval() {
        let s = summary(&[1.0, 2.0, 3.0]);
        assert_eq!((s.mean, s.sd, s.n), (2.0, 1.0, 3));
        close(s.half_width, 4.302_653 / 3f64.sqrt(), 1e-5);
    }

    #[test]
    fn welch_matches_a_worked_example() {
        // By hand: variances 5/3 and 13/3 over n = 4, t = −3 / √1.5, df = 2.25 / 0.449 07.
        let (a, b) = ([1.0, 2.0, 3.0, 4.0], [3.0, 5.0, 6.0, 8.0]);
        let w = welch(&a, &b).expect("two samples");
        close(w.diff / w.se, -2.449_49, 1e-4);
        close(w.df, 5.010_31, 1e-4);
    }

    #[test]
    fn the_three_verdicts() {
        let y = [1.0, 1.02, 0.98];
        // Far worse and tight: worse.
        let (v, p) = compare(&[2.0, 2.1, 1.9], &y, Better::Lower, 0.25, Rule::OneSided);
        assert_eq!(v, Comparison::Worse, "{p:?}");
        // Equal and tight: not worse.
        assert_eq!(
            compare(&[1.0, 1.01, 0.99], &y, Better::Lower, 0.25, Rule::OneSided).0,
            Comparison::NotWorse
        );
        // Wide spread: inconclusive.
        assert_eq!(
            compare(&[0.2, 2.5, 1.0], &y, Better::Lower, 0.25, Rule::OneSided).0,
            Comparison::Inconclusive
        );
        // Higher is better: a lower speed is worse.
        assert_eq!(
            compare(&[0.5, 0.52, 0.48], &y, Better::Higher, 0.2, Rule::OneSided).0,
            Comparison::Worse
        );
        // One seed cannot decide.
        assert_eq!(
            compare(&[5.0], &y, Better::Lower, 0.25, Rule::OneSided).0,
            Comparison::Inconclusive
        );
    }

    #[test]
    fn the_symmetric_rule_says_worse_only_when_the_whole_interval_is_beyond_the_margin() {
        let y = [1.0, 1.02, 0.98];
        // Far worse and tight: worse under both.
        let far = [2.0, 2.1, 1.9];
        for rule in Rule::ALL {
            assert_eq!(
                compare(&far, &y, Better::Lower, 0.25, rule).0,
                Comparison::Worse
            );
        }
        // The mean is beyond the margin and p < 0.05, but the interval reaches back past it:
        // worse one-sided, inconclusive symmetric (the C2 case of the first grids).
        let x = [1.3, 1.5, 1.7];
        let (one, p) = compare(&x, &y, Better::Lower, 0.25, Rule::OneSided);
        let (sym, _) = compare(&x, &y, Better::Lower, 0.25, Rule::Symmetric);
        assert_eq!(
            (one, sym),
            (Comparison::Worse, Comparison::Inconclusive),
            "{p:?}"
        );
        // "Not worse" is one test under both.
        let same = [1.0, 1.01, 0.99];
        for rule in Rule::ALL {
            assert_eq!(
                compare(&same, &y, Better::Lower, 0.25, rule).0,
                Comparison::NotWorse
            );
        }
        // Higher is better: the interval of a speed far below is wholly beyond the margin.
        let slow = [0.5, 0.52, 0.48];
        assert_eq!(
            compare(&slow, &y, Better::Higher, 0.2, Rule::Symmetric).0,
            Comparison::Worse
        );
    }
}
