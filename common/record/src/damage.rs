//! What damage in a recording cost: the episodes that had a message in a damaged stretch.
//!
//! Log times are monotonic within a file, so a damaged stretch can only have held messages
//! with log times between the last message before it and the first after it (narrowed to its
//! chunk header's times when those agree). An episode missing any message is recovered never;
//! it is lost to a stretch whose times meet the times its missing messages can have, in flight
//! when the writer stopped, or, if neither explains it, a contradiction that refuses the file.

use serde::Serialize;
use std::collections::BTreeMap;

/// A stretch of a recording that could not be read, and the episodes lost with it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset where the unreadable stretch begins; `None` when only a CRC over a whole
    /// section tells of it.
    pub at: Option<u64>,
    /// Bytes skipped, up to the next readable record.
    pub bytes: u64,
    /// What is wrong with its first record.
    pub why: String,
    /// 1-based ordinal of the first chunk lost in it, and how many chunks were lost (0: none).
    pub first_chunk: usize,
    pub chunks: usize,
    /// Whether it lies after the data section (in the summary or past the closing magic),
    /// where no messages are.
    pub in_summary: bool,
    /// Log times (ns, inclusive) the messages lost in it can have; `None`: it held none.
    pub window: Option<(u64, u64)>,
    /// The episodes with a message in it, by sequence number.
    pub lost: Vec<LostEpisode>,
}

/// An episode lost to damage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct LostEpisode {
    /// Global env index; `None` when no message of the episode survived.
    pub env: Option<u32>,
    /// Sequence number within the file (the `/episode` and `/step` field `episode`).
    pub episode: u32,
}

impl std::fmt::Display for LostEpisode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.env {
            Some(env) => write!(f, "env {env} episode {}", self.episode),
            None => write!(f, "episode {} (env unknown)", self.episode),
        }
    }
}

impl Damage {
    /// Damage only a CRC over a whole section tells of: no place, no messages lost.
    pub(super) fn unlocated(why: &str, in_summary: bool) -> Damage {
        Damage {
            at: None,
            bytes: 0,
            why: why.into(),
            first_chunk: 0,
            chunks: 0,
            in_summary,
            window: None,
            lost: Vec::new(),
        }
    }

    /// Where it is and why, e.g. `byte 123456 (chunk 7 of 40: chunk: CRC mismatch)`.
    pub fn place(&self, total_chunks: usize) -> String {
        let Some(at) = self.at else {
            return format!("an unknown place ({})", self.why);
        };
        let last = self.first_chunk + self.chunks.saturating_sub(1);
        let which = match self.chunks {
            _ if self.in_summary => "after the data section".to_string(),
            0 => "outside the chunks".to_string(),
            1 => format!("chunk {} of {total_chunks}", self.first_chunk),
            _ => format!("chunks {}-{last} of {total_chunks}", self.first_chunk),
        };
        format!("byte {at} ({which}: {})", self.why)
    }
}

/// What the readable part of a file shows of one episode.
#[derive(Clone, Debug)]
pub(super) struct Seen {
    pub env: u32,
    /// Its `/episode` message's start and end times, if that message was read.
    pub info_span: Option<(u64, u64)>,
    /// Times of its first and last step read.
    pub steps: Option<(u64, u64)>,
    /// Its steps read are t = 0, 1, … in order, each with its `/tf`.
    pub contiguous: bool,
    /// Contiguous, with an `/episode` message and as many steps as it says.
    pub complete: bool,
}

impl Seen {
    fn start(&self) -> u64 {
        self.info_span.or(self.steps).map_or(0, |t| t.0)
    }

    fn end(&self) -> u64 {
        self.info_span.or(self.steps).map_or(0, |t| t.1)
    }
}

/// What became of an episode seen in the readable part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Fate {
    Recovered,
    /// Begun, never ended in the file: the writer finished or died during it.
    InFlight,
    /// Lost to `damage[i]`.
    Lost(usize),
    /// Incomplete, and no damage or end of the writer explains it.
    Unexplained,
}

/// Judges every episode of `seen` (by sequence number) against the windows of `damage`,
/// and fills each stretch's `lost` list, also with sequence numbers no readable message
/// carries whose episodes could lie wholly in a stretch.
pub(super) fn judge(seen: &BTreeMap<u32, Seen>, damage: &mut [Damage]) -> BTreeMap<u32, Fate> {
    let j = Judge::new(seen, damage);
    let mut fates = BTreeMap::new();
    for (&seq, s) in seen {
        let fate = j.fate(s);
        if let Fate::Lost(i) = fate {
            damage[i].lost.push(LostEpisode {
                env: Some(s.env),
                episode: seq,
            });
        }
        fates.insert(seq, fate);
    }
    // Sequence numbers are given in the order episodes begin: a missing one began between
    // its neighbours' starts.
    let max_seq = seen.keys().next_back().copied().unwrap_or(0);
    for seq in (0..max_seq).filter(|k| !seen.contains_key(k)) {
        let lo = seen.range(..seq).next_back().map_or(0, |(_, s)| s.start());
        let hi = seen
            .range(seq..)
            .next()
            .map_or(u64::MAX, |(_, s)| s.start());
        if let Some(i) = j.meets((lo, hi)) {
            damage[i].lost.push(LostEpisode {
                env: None,
                episode: seq,
            });
        }
    }
    for d in damage.iter_mut() {
        d.lost.sort_by_key(|l| l.episode);
    }
    fates
}

/// What the judgement of one episode needs of the whole file.
struct Judge {
    windows: Vec<Option<(u64, u64)>>,
    /// The last step time read.
    t_last: Option<u64>,
    /// Whether damage after the last step read could hold the later steps of any episode in
    /// flight.
    past_end: bool,
    /// Per env, the start and the end times of its episodes, each sorted.
    times: BTreeMap<u32, (Vec<u64>, Vec<u64>)>,
}

impl Judge {
    fn new(seen: &BTreeMap<u32, Seen>, damage: &[Damage]) -> Judge {
        let t_last = seen.values().filter_map(|s| s.steps.map(|t| t.1)).max();
        let windows: Vec<Option<(u64, u64)>> = damage.iter().map(|d| d.window).collect();
        let past_end = windows
            .iter()
            .any(|w| w.is_some_and(|w| t_last.is_none_or(|t| w.1 > t)));
        let mut times: BTreeMap<u32, (Vec<u64>, Vec<u64>)> = BTreeMap::new();
        for s in seen.values() {
            let t = times.entry(s.env).or_default();
            t.0.push(s.start());
            t.1.push(s.end());
        }
        for t in times.values_mut() {
            t.0.sort_unstable();
            t.1.sort_unstable();
        }
        Judge {
            windows,
            t_last,
            past_end,
            times,
        }
    }

    /// The first damaged stretch whose window meets `span`.
    fn meets(&self, span: (u64, u64)) -> Option<usize> {
        self.windows
            .iter()
            .position(|w| w.is_some_and(|w| w.0 <= span.1 && span.0 <= w.1))
    }

    /// When env `env` began its next episode after `t`: an episode seen until `t` ended by then.
    fn next_start(&self, env: u32, t: u64) -> u64 {
        let v = &self.times[&env].0;
        v.get(v.partition_point(|s| *s <= t))
            .copied()
            .unwrap_or(u64::MAX)
    }

    /// When env `env` ended its episode before `t`: an episode seen from `t` began after.
    fn prev_end(&self, env: u32, t: u64) -> u64 {
        let v = &self.times[&env].1;
        v[..v.partition_point(|e| *e < t)]
            .last()
            .copied()
            .unwrap_or(0)
    }

    /// The log times the missing messages of `s` can have.
    fn missing_span(&self, s: &Seen) -> (u64, u64) {
        match (s.info_span, s.steps) {
            (Some(span), _) => span,
            // Steps t = 0.. all there: what is missing came after the last.
            (None, Some((_, last))) if s.contiguous => (last, self.next_start(s.env, last)),
            (None, Some((first, last))) => {
                (self.prev_end(s.env, first), self.next_start(s.env, last))
            }
            (None, None) => (s.start(), s.start()),
        }
    }

    fn fate(&self, s: &Seen) -> Fate {
        let unended = s.info_span.is_none() && s.contiguous;
        if s.complete {
            Fate::Recovered
        } else if unended && s.steps.map(|t| t.1) == self.t_last && !self.past_end {
            Fate::InFlight
        } else if let Some(i) = self.meets(self.missing_span(s)) {
            Fate::Lost(i)
        } else if unended {
            Fate::InFlight
        } else {
            Fate::Unexplained
        }
    }
}
