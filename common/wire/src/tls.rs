//! Mutual TLS on the link (`tls/` endpoints): each side's certificate folder, the Zenoh
//! settings that make both sides present a certificate of the run's CA, and the refusals
//! Zenoh reports only through `tracing`.
//!
//! `ganglion-learner keys` writes the folders: `ca.pem` (the run's CA), `cert.pem` and
//! `key.pem` (this role's certificate and private key).

use super::{Endpoint, WireError};
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One role's certificate folder: `ca.pem`, `cert.pem` and `key.pem`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TlsFiles {
    dir: PathBuf,
}

impl TlsFiles {
    pub const CA: &str = "ca.pem";
    pub const CERT: &str = "cert.pem";
    pub const KEY: &str = "key.pem";

    /// The folder `dir`, once its three files are there.
    pub fn open(dir: &Path) -> Result<Self, WireError> {
        for f in [Self::CA, Self::CERT, Self::KEY] {
            let p = dir.join(f);
            if !p.is_file() {
                return Err(WireError::Link {
                    what: format!("--tls {}", dir.display()),
                    detail: format!(
                        "no {f} in it (make the folders with `ganglion-learner keys --out DIR`, then give DIR/learner or DIR/actor-K)"
                    ),
                });
            }
        }
        Ok(TlsFiles {
            dir: dir.to_path_buf(),
        })
    }

    /// The endpoint `at` given with `flag` (`--listen`, `--connect`) and its certificates by
    /// [`Self::for_link`]: the one way learner and actor read their link's flags.
    pub fn link(
        flag: &str,
        at: &str,
        tls: Option<&Path>,
        insecure: bool,
    ) -> Result<(Endpoint, Option<Self>), WireError> {
        let endpoint: Endpoint = at
            .parse()
            .map_err(|e: String| WireError::Insecure(format!("{flag} {e}")))?;
        let tls = Self::for_link(&endpoint, flag, tls, insecure)?;
        Ok((endpoint, tls))
    }

    /// The certificates of a link at `endpoint`, given with `flag` (`--listen`, `--connect`)
    /// and `--tls` = `tls`: `tls/` needs them, plain `tcp/` takes none, and `tcp/` off
    /// loopback is refused unless `insecure` (`--insecure-network`, which warns).
    pub fn for_link(
        endpoint: &Endpoint,
        flag: &str,
        tls: Option<&Path>,
        insecure: bool,
    ) -> Result<Option<Self>, WireError> {
        let role = if flag == "--listen" {
            "DIR/learner"
        } else {
            "DIR/actor-K"
        };
        let plain = endpoint.to_string().replacen("tcp/", "tls/", 1);
        match (endpoint.is_tls(), tls) {
            (true, Some(dir)) => Self::open(dir).map(Some),
            (true, None) => Err(WireError::Insecure(format!(
                "{flag} {endpoint} needs --tls {role}, a certificate folder of `ganglion-learner keys --out DIR`"
            ))),
            (false, Some(dir)) => Err(WireError::Insecure(format!(
                "--tls {}: {flag} {endpoint} is plain tcp/; certificates are used over tls/ only",
                dir.display()
            ))),
            (false, None) if endpoint.is_loopback() => Ok(None),
            (false, None) if insecure => {
                eprintln!(
                    "warning: {flag} {endpoint} is plain TCP off loopback (--insecure-network): nothing is encrypted, and anyone who reaches the port can join the run and send it rollouts"
                );
                Ok(None)
            }
            (false, None) => Err(WireError::Insecure(format!(
                "{flag} {endpoint}: plain TCP off loopback lets anyone who reaches the port join the run; make certificates with `ganglion-learner keys --out DIR --host HOST`, then use {flag} {plain} --tls {role} (or pass --insecure-network)"
            ))),
        }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn file(&self, name: &str) -> String {
        self.dir.join(name).display().to_string()
    }

    /// Zenoh's TLS settings for this folder: the run's CA is the only root, both sides
    /// present their certificate (`enable_mtls`), and the learner's name is verified.
    pub(crate) fn apply(&self, c: &mut zenoh::Config, listen: bool) -> Result<(), WireError> {
        let (key, cert) = if listen {
            ("listen_private_key", "listen_certificate")
        } else {
            ("connect_private_key", "connect_certificate")
        };
        let q = |s: String| serde_json::Value::String(s).to_string();
        let set = [
            ("root_ca_certificate", q(self.file(Self::CA))),
            (key, q(self.file(Self::KEY))),
            (cert, q(self.file(Self::CERT))),
            ("enable_mtls", "true".to_string()),
            ("verify_name_on_connect", "true".to_string()),
        ];
        for (k, v) in set {
            c.insert_json5(&format!("transport/link/tls/{k}"), &v)
                .map_err(|e| WireError::Link {
                    what: format!("zenoh tls setting {k}"),
                    detail: e.to_string(),
                })?;
        }
        Ok(())
    }
}

/// A peer whose TLS handshake failed, as Zenoh's listener reported it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal {
    pub peer: String,
    pub why: String,
}

/// Refusals not yet taken by [`Refusals::drain`], oldest first, at most [`QUEUE`] of them.
static QUEUE_: Mutex<VecDeque<Refusal>> = Mutex::new(VecDeque::new());
const QUEUE: usize = 256;
/// One line per peer at most this often; the lines between are counted.
const LOG_EVERY: Duration = Duration::from_secs(10);

/// Catches the handshakes Zenoh's TLS listener refuses. Zenoh says so only through `tracing`
/// (a warning with the peer's address, which our patch of `zenoh-link-tls` adds), so this is
/// the process's `tracing` subscriber: it keeps those warnings and drops every other event.
pub struct Refusals;

impl Refusals {
    /// Installs the subscriber once per process (a second call does nothing).
    pub fn install() {
        let _ = tracing::subscriber::set_global_default(Refusals);
    }

    /// The refusals since the last call.
    pub fn drain() -> Vec<Refusal> {
        QUEUE_
            .lock()
            .map(|mut q| q.drain(..).collect())
            .unwrap_or_default()
    }
}

fn is_refusal(m: &tracing::Metadata<'_>) -> bool {
    m.is_event() && m.level() == &tracing::Level::WARN && m.target().starts_with("zenoh_link_tls")
}

impl tracing::Subscriber for Refusals {
    fn register_callsite(
        &self,
        m: &'static tracing::Metadata<'static>,
    ) -> tracing::subscriber::Interest {
        if is_refusal(m) {
            tracing::subscriber::Interest::always()
        } else {
            tracing::subscriber::Interest::never()
        }
    }

    fn enabled(&self, m: &tracing::Metadata<'_>) -> bool {
        is_refusal(m)
    }

    fn new_span(&self, _: &tracing::span::Attributes<'_>) -> tracing::span::Id {
        tracing::span::Id::from_u64(1)
    }

    fn record(&self, _: &tracing::span::Id, _: &tracing::span::Record<'_>) {}

    fn record_follows_from(&self, _: &tracing::span::Id, _: &tracing::span::Id) {}

    fn event(&self, event: &tracing::Event<'_>) {
        let mut f = Fields::default();
        event.record(&mut f);
        let Some(peer) = f.peer else { return };
        if let Ok(mut q) = QUEUE_.lock() {
            if q.len() >= QUEUE {
                q.pop_front();
            }
            q.push_back(Refusal {
                peer,
                why: f.message.unwrap_or_default(),
            });
        }
    }

    fn enter(&self, _: &tracing::span::Id) {}

    fn exit(&self, _: &tracing::span::Id) {}
}

#[derive(Default)]
struct Fields {
    peer: Option<String>,
    message: Option<String>,
}

impl tracing::field::Visit for Fields {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        let v = format!("{value:?}");
        match field.name() {
            "peer" => self.peer = Some(v),
            "message" => self.message = Some(v),
            _ => {}
        }
    }

    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        match field.name() {
            "peer" => self.peer = Some(value.to_string()),
            "message" => self.message = Some(value.to_string()),
            _ => {}
        }
    }
}

/// Refusal lines, at most one per peer address every [`LOG_EVERY`], with the count of those
/// left out in between.
#[derive(Default)]
pub struct RefusalLog {
    last: HashMap<String, (Instant, u64)>,
    pub total: u64,
}

impl RefusalLog {
    /// The lines to log for `new` refusals at `now`.
    pub fn lines(&mut self, new: Vec<Refusal>, now: Instant) -> Vec<String> {
        let mut out = Vec::new();
        for r in new {
            self.total += 1;
            // One line per host: the port of each retry differs.
            let peer = r
                .peer
                .rsplit_once(':')
                .map_or(&*r.peer, |(h, _)| h)
                .to_string();
            match self.last.get_mut(&peer) {
                Some((at, quiet)) if now.duration_since(*at) < LOG_EVERY => *quiet += 1,
                slot => {
                    let quiet = slot.map_or(0, |(_, q)| *q);
                    let more = match quiet {
                        0 => String::new(),
                        n => format!(" ({n} more from it since the last line)"),
                    };
                    out.push(format!(
                        "refused a link from {}: {}{more}; nothing it sent reaches the run",
                        r.peer, r.why
                    ));
                    self.last.insert(peer, (now, 0));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refusal(peer: &str) -> Refusal {
        Refusal {
            peer: peer.into(),
            why: "invalid peer certificate: UnknownIssuer".into(),
        }
    }

    #[test]
    fn refusals_are_logged_once_per_peer_every_ten_seconds_with_the_rest_counted() {
        let mut log = RefusalLog::default();
        let t0 = Instant::now();
        let burst = vec![refusal("10.0.0.9:5001"), refusal("10.0.0.9:5002")];
        let first = log.lines(burst, t0);
        assert_eq!(first.len(), 1, "{first:?}");
        assert!(first[0].contains("refused") && first[0].contains("10.0.0.9:5001"));
        let other = log.lines(vec![refusal("10.0.0.7:1")], t0);
        assert_eq!(other.len(), 1, "another peer gets its own line");
        assert!(log.lines(vec![refusal("10.0.0.9:5003")], t0).is_empty());
        let later = log.lines(vec![refusal("10.0.0.9:5004")], t0 + LOG_EVERY);
        assert_eq!(later.len(), 1);
        assert!(later[0].contains("(2 more from it"), "{later:?}");
        assert_eq!(log.total, 5);
    }

    #[test]
    fn plain_tcp_is_refused_off_loopback_unless_insecure_and_tls_needs_its_folder() {
        let ep = |s: &str| s.parse::<Endpoint>().expect("endpoint");
        let link = |s: &str, insecure| TlsFiles::for_link(&ep(s), "--listen", None, insecure);
        for on_loopback in ["tcp/127.0.0.1:7447", "tcp/localhost:1", "tcp/[::1]:7447"] {
            assert!(
                matches!(link(on_loopback, false), Ok(None)),
                "{on_loopback}"
            );
        }
        let e = link("tcp/0.0.0.0:7447", false).expect_err("refused");
        assert!(e.to_string().contains("ganglion-learner keys"), "{e}");
        assert!(e.to_string().contains("--listen tls/0.0.0.0:7447"), "{e}");
        assert!(matches!(link("tcp/10.0.0.1:7447", true), Ok(None)));
        let e = link("tls/10.0.0.1:7447", false).expect_err("no --tls");
        assert!(e.to_string().contains("needs --tls DIR/learner"), "{e}");
        assert!("udp/1.2.3.4:5".parse::<Endpoint>().is_err());
    }

    #[test]
    fn a_folder_without_its_files_is_refused_naming_the_missing_file() {
        let dir = std::env::temp_dir().join(format!("ganglion-tls-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp folder");
        std::fs::write(dir.join(TlsFiles::CA), "x").expect("ca");
        let e = TlsFiles::open(&dir).expect_err("no cert.pem");
        assert!(e.to_string().contains("no cert.pem"), "{e}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
