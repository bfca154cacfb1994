//! The valid range of every numeric knob of a run, [`Limit`] (a bound that can be switched
//! off by name), and [`KnobError`], the one error a bad value gives.
//!
//! Every range has a finite upper bound, so NaN, infinities and absurd magnitudes are all out
//! of range. An error names the key, the value and the range in one line:
//! `lr = 1e300 is out of range (0, 1]`.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A setting that is out of its range or inconsistent with another.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum KnobError {
    #[error("{} is out of range {range}", spelled(key, value))]
    OutOfRange {
        key: String,
        value: String,
        range: String,
    },
    #[error("{}: {reason}", spelled(key, value))]
    Invalid {
        key: String,
        value: String,
        reason: String,
    },
    /// A key of the `[task]` table; the message names it (`task.ctrl_cost = …`).
    #[error("{0}")]
    Task(String),
}

impl KnobError {
    /// `key = value` is not valid because of `reason`.
    pub fn invalid(key: &str, value: impl fmt::Display, reason: impl Into<String>) -> Self {
        KnobError::Invalid {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// `--flag value` for a command-line flag, `key = value` for a file's key.
fn spelled(key: &str, value: &str) -> String {
    if key.starts_with("--") {
        format!("{key} {value}")
    } else {
        format!("{key} = {value}")
    }
}

/// A number as a user would write it: `1e300` and `1e-12`, not 301 digits or `0.000000000001`.
pub trait Shown: Copy + PartialOrd {
    fn shown(self) -> String;
}

impl Shown for f64 {
    fn shown(self) -> String {
        let a = self.abs();
        if self == 0.0 || !self.is_finite() || (1e-4..1e6).contains(&a) {
            format!("{self}")
        } else {
            format!("{self:e}")
        }
    }
}

impl Shown for u64 {
    fn shown(self) -> String {
        self.to_string()
    }
}

impl Shown for u32 {
    fn shown(self) -> String {
        self.to_string()
    }
}

impl Shown for usize {
    fn shown(self) -> String {
        self.to_string()
    }
}

/// A range `[lo, hi]`, or `(lo, hi]` when `lo` itself is excluded. The upper bound is always
/// included and finite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range<T> {
    pub lo: T,
    pub lo_open: bool,
    pub hi: T,
}

impl<T: Shown> Range<T> {
    /// `[lo, hi]`.
    pub const fn closed(lo: T, hi: T) -> Self {
        Range {
            lo,
            lo_open: false,
            hi,
        }
    }

    /// `(lo, hi]`.
    pub const fn open_closed(lo: T, hi: T) -> Self {
        Range {
            lo,
            lo_open: true,
            hi,
        }
    }

    pub fn contains(&self, v: T) -> bool {
        let above = if self.lo_open {
            v > self.lo
        } else {
            v >= self.lo
        };
        above && v <= self.hi
    }

    /// `Ok` when `v` is in range, else the error naming `key`, `v` and the range.
    pub fn check(&self, key: &str, v: T) -> Result<(), KnobError> {
        if self.contains(v) {
            Ok(())
        } else {
            Err(KnobError::OutOfRange {
                key: key.into(),
                value: v.shown(),
                range: self.to_string(),
            })
        }
    }
}

impl<T: Shown> fmt::Display for Range<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.lo_open { "(" } else { "[" };
        write!(f, "{open}{}, {}]", self.lo.shown(), self.hi.shown())
    }
}

/// A clipping bound that can be switched off: in TOML a number, or the string `"off"`. It
/// serialises back the same way, so a run's `config.toml` round-trips.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Limit {
    /// No clipping at all.
    Off,
    /// Clip at this bound.
    At(f64),
}

impl Limit {
    /// The bound, infinite when off (clipping to ±∞ changes nothing).
    pub fn bound(self) -> f64 {
        match self {
            Limit::Off => f64::INFINITY,
            Limit::At(x) => x,
        }
    }

    /// `Ok` when off or when the bound is in `range`.
    pub fn check(self, key: &str, range: &Range<f64>) -> Result<(), KnobError> {
        match self {
            Limit::Off => Ok(()),
            Limit::At(x) if range.contains(x) => Ok(()),
            Limit::At(x) => Err(KnobError::OutOfRange {
                key: key.into(),
                value: x.shown(),
                range: format!("{range} or \"off\""),
            }),
        }
    }
}

impl Serialize for Limit {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Limit::Off => s.serialize_str("off"),
            Limit::At(x) => s.serialize_f64(*x),
        }
    }
}

impl<'de> Deserialize<'de> for Limit {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Limit;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or \"off\"")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Limit, E> {
                Ok(Limit::At(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Limit, E> {
                Ok(Limit::At(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Limit, E> {
                Ok(Limit::At(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Limit, E> {
                if v == "off" {
                    Ok(Limit::Off)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// The ranges of the `[run]` table and of `train`'s flags.
pub mod run {
    use super::Range;

    /// Env steps of a run (`steps`, `--steps`).
    pub const STEPS: Range<u64> = Range::closed(1, 1_000_000_000_000);
    /// Envs over all collectors (`envs`, `--envs`).
    pub const ENVS: Range<usize> = Range::closed(1, 4096);
    /// Actor processes; 0 collects in the learner (`actors`, `--actors`).
    pub const ACTORS: Range<usize> = Range::closed(0, 64);
    /// Envs of one actor process (`--envs-per-actor`).
    pub const ENVS_PER_ACTOR: Range<usize> = Range::closed(1, 1024);
    /// The policy's feature dimension k (`feature_dim`, `--feature-dim`).
    pub const FEATURE_DIM: Range<usize> = Range::closed(1, 1024);
    /// Size at which recording files rotate, MiB (`rotate_mib`, `--rotate-mib`).
    pub const ROTATE_MIB: Range<u64> = Range::closed(1, 1 << 20);
}

/// The ranges of the offline commands' numeric flags (`eval`, `describe`, `bench`); each is
/// wide enough for any real use and finite, so a typo is refused before any work starts.
pub mod cmd {
    use super::Range;

    /// Evaluation episodes (`eval --episodes`).
    pub const EPISODES: Range<usize> = Range::closed(1, 1_000_000);
    /// Env steps per repeat (`bench sim --steps`).
    pub const BENCH_STEPS: Range<usize> = Range::closed(1, 100_000_000);
    /// Repeats of a measurement (`bench sim --repeats`, `bench ipc --repeats`).
    pub const REPEATS: Range<usize> = Range::closed(1, 100_000);
    /// Seconds per repeat, at least (`bench sim --seconds`).
    pub const SECONDS: Range<f64> = Range::closed(0.0, 3600.0);
    /// Physics substeps per rollout (`bench sim --substeps`).
    pub const SUBSTEPS: Range<usize> = Range::closed(1, 1_000_000_000);
    /// Floats in one weights broadcast (`bench ipc --floats`).
    pub const FLOATS: Range<usize> = Range::closed(1, 1 << 28);
    /// PPO iterations per mode (`bench train --iterations`).
    pub const ITERATIONS: Range<usize> = Range::closed(1, 100_000);
    /// Actor certificate folders (`keys --actors`).
    pub const KEY_ACTORS: Range<usize> = Range::closed(1, 4096);
    /// The share of actors' rollouts the learner re-simulates (`train --verify-rollouts`).
    pub const VERIFY_FRACTION: Range<f64> = Range::closed(0.0, 1.0);
    /// Days a certificate is valid (`keys --days`).
    pub const KEY_DAYS: Range<u32> = Range::closed(1, 36_500);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct T {
        clip: Limit,
    }

    fn check(text: &str, expected: Result<Limit, &str>) {
        let got = toml::from_str::<T>(text).map(|t| t.clip);
        match (got, expected) {
            (Ok(l), Ok(e)) => assert_eq!(l, e, "{text}"),
            (Err(e), Err(want)) => assert!(e.message().contains(want), "{text}: {e}"),
            (got, want) => panic!("{text}: got {got:?}, want {want:?}"),
        }
    }

    #[test]
    fn limit_reads_a_number_or_off() {
        check("clip = 0.5", Ok(Limit::At(0.5)));
        check("clip = 3", Ok(Limit::At(3.0)));
        check("clip = \"off\"", Ok(Limit::Off));
        check("clip = \"of\"", Err("expected a number or \"off\""));
        check("clip = true", Err("expected a number or \"off\""));
    }

    #[test]
    fn limit_round_trips_through_toml() {
        for clip in [Limit::Off, Limit::At(0.5), Limit::At(10.0)] {
            let text = toml::to_string(&T { clip }).expect("serialises");
            assert_eq!(toml::from_str::<T>(&text).expect("reads back"), T { clip });
        }
        assert_eq!(
            toml::to_string(&T { clip: Limit::Off }).expect("serialises"),
            "clip = \"off\"\n"
        );
    }

    #[test]
    fn out_of_range_names_key_value_and_range() {
        let lr = Range::open_closed(0.0, 1.0);
        assert_eq!(
            lr.check("lr", 1e300).map_err(|e| e.to_string()),
            Err("lr = 1e300 is out of range (0, 1]".into())
        );
        assert!(lr.check("lr", 0.0).is_err());
        assert!(lr.check("lr", f64::NAN).is_err());
        assert!(lr.check("lr", f64::INFINITY).is_err());
        assert!(lr.check("lr", 1.0).is_ok());
        let eps = Range::closed(1e-12, 1e-2);
        assert_eq!(
            eps.check("adam_eps", 0.5).map_err(|e| e.to_string()),
            Err("adam_eps = 0.5 is out of range [1e-12, 0.01]".into())
        );
        assert_eq!(
            run::ENVS.check("--envs", 0).map_err(|e| e.to_string()),
            Err("--envs 0 is out of range [1, 4096]".into())
        );
        assert_eq!(
            Limit::At(-1.0)
                .check("obs_clip", &Range::open_closed(0.0, 1000.0))
                .map_err(|e| e.to_string()),
            Err("obs_clip = -1 is out of range (0, 1000] or \"off\"".into())
        );
        assert!(Limit::Off.check("obs_clip", &lr).is_ok());
    }
}
