//! Actors on other hosts: iceoryx2's link over Zenoh (`iceoryx2-link`, its tunnel backend and
//! the Zenoh carrier), run in a thread of each process.
//!
//! Each side creates its services with our QoS first and only then lets the link see them, so
//! the link opens ours instead of mirroring the other side's with default settings; the link's
//! own ports (a publisher and a subscriber, or a notifier and a listener, per service and link)
//! are counted in the services' limits ([`Limits::linked`]). The link's filter admits only the
//! run's services and [`JOIN`]. The learner listens on an endpoint and each actor connects to
//! it; Zenoh's multicast scouting is off. Over `tls/` both sides present a certificate of the
//! run's CA ([`TlsFiles`]), so nothing without one joins; plain `tcp/` is for loopback, or
//! needs `--insecure-network`.

use super::carrier::{LinkCarrier, LinkFault, Waker};
use super::guard::FrameGuard;
use super::{TlsFiles, WireError, iox};
use iceoryx2::service::service_name::ServiceName;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The service a learner announces its run on to actors that join over the link.
pub const JOIN: &str = "ganglion/join";
/// How long a joining actor waits for a learner.
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(30);
/// How often the link looks for new and gone services.
/// How often the link looks for new and gone services at first, and after the run's services
/// are admitted; the wait grows by half each time up to [`DISCOVER_SETTLED`]. Each look lists
/// every service of the domain with its nodes (reading each node's details file), which at a
/// steady 100 ms took each process's link thread about 4 % of a core.
const DISCOVER_EVERY: Duration = Duration::from_millis(100);
/// The longest wait between two looks: a service that appears later (an actor joining a
/// running learner) is bridged within it.
const DISCOVER_SETTLED: Duration = Duration::from_secs(1);
/// The longest the link thread sleeps before it moves local samples on. Rollouts, weights,
/// handovers and events wake it at once ([`Waker`]); status beats and heartbeats, every
/// [`TICK`](super::TICK), wait for this.
const PROPAGATE_EVERY: Duration = Duration::from_millis(20);

/// `tcp/HOST:PORT` or `tls/HOST:PORT`, checked.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoint(String);

impl std::str::FromStr for Endpoint {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad = |why: &str| format!("`{s}` is not tls/HOST:PORT or tcp/HOST:PORT: {why}");
        let rest = s
            .strip_prefix("tcp/")
            .or_else(|| s.strip_prefix("tls/"))
            .ok_or_else(|| bad("it must start with tls/ or tcp/"))?;
        let (host, port) = rest.rsplit_once(':').ok_or_else(|| bad("no :PORT"))?;
        if host.is_empty() {
            return Err(bad("no HOST"));
        }
        match port.parse::<u16>() {
            Ok(p) if p > 0 => Ok(Endpoint(s.to_string())),
            _ => Err(bad("PORT must be 1-65535")),
        }
    }
}

impl Endpoint {
    /// Whether the link is Zenoh's TLS transport (mutual TLS with `--tls`).
    pub fn is_tls(&self) -> bool {
        self.0.starts_with("tls/")
    }

    /// The HOST of `proto/HOST:PORT`, without an IPv6 address's brackets.
    pub fn host(&self) -> &str {
        let rest = &self.0[4..];
        let host = rest.rsplit_once(':').map_or(rest, |(h, _)| h);
        host.trim_start_matches('[').trim_end_matches(']')
    }

    /// Whether HOST is this machine only: `localhost`, 127.0.0.0/8 or ::1.
    pub fn is_loopback(&self) -> bool {
        let h = self.host();
        h == "localhost"
            || h.parse::<std::net::IpAddr>()
                .is_ok_and(|ip| ip.is_loopback())
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Which end of the TCP connection this process is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The learner: listens.
    Listen,
    /// An actor: connects, and Zenoh retries until the learner listens.
    Connect,
}

/// How many ports of each kind a run's services must admit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    pub slots: usize,
    /// Links that may hold ports on the services of one host: one per actor process on the
    /// actors' hosts, plus the learner's.
    pub links: usize,
}

impl Limits {
    /// Services reached over the link: room for a link per actor and the learner's.
    pub fn linked(slots: usize) -> Self {
        Limits {
            slots,
            links: slots + 1,
        }
    }
}

impl From<usize> for Limits {
    fn from(slots: usize) -> Self {
        Limits { slots, links: 0 }
    }
}

fn zenoh_config(
    endpoint: &Endpoint,
    side: Side,
    tls: Option<&TlsFiles>,
) -> Result<zenoh::Config, WireError> {
    let bad = |e: Box<dyn std::error::Error + Send + Sync>| WireError::Link {
        what: format!("zenoh config for {endpoint}"),
        detail: e.to_string(),
    };
    let mut c = zenoh::Config::default();
    let list = format!("[\"{endpoint}\"]");
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(bad)?;
    // Actors reach the learner alone (gossip would connect them to each other).
    c.insert_json5("scouting/gossip/enabled", "false")
        .map_err(bad)?;
    match (endpoint.is_tls(), tls) {
        (true, Some(t)) => t.apply(&mut c, side == Side::Listen)?,
        (true, None) => {
            return Err(WireError::Link {
                what: endpoint.to_string(),
                detail: "a tls/ link needs --tls DIR (make it with `ganglion-learner keys`)".into(),
            });
        }
        (false, Some(t)) => {
            return Err(WireError::Link {
                what: format!("--tls {}", t.dir().display()),
                detail: format!("{endpoint} is plain tcp/: use tls/ with certificates"),
            });
        }
        (false, None) => {}
    }
    match side {
        Side::Listen => {
            c.insert_json5("mode", "\"peer\"").map_err(bad)?;
            c.insert_json5("listen/endpoints", &list).map_err(bad)?;
            c.insert_json5("connect/endpoints", "[]").map_err(bad)?;
        }
        Side::Connect => {
            c.insert_json5("mode", "\"peer\"").map_err(bad)?;
            c.insert_json5("listen/endpoints", "[]").map_err(bad)?;
            c.insert_json5("connect/endpoints", &list).map_err(bad)?;
            // A session that does not reach the learner within 1 s fails (Zenoh does not try
            // again after a failed first connect); `open_carrier` opens another.
            c.insert_json5("connect/timeout_ms", "1000").map_err(bad)?;
            c.insert_json5("connect/exit_on_failure", "true")
                .map_err(bad)?;
        }
    }
    Ok(c)
}

/// Which services the link carries: [`JOIN`], and the run's once it is known.
#[derive(Clone, Default)]
pub struct Scope(Arc<Mutex<Option<String>>>);

impl Scope {
    /// The run whose services are admitted, if known yet.
    fn run(&self) -> Option<String> {
        self.0.lock().ok().and_then(|r| r.clone())
    }

    fn admits(&self, name: &ServiceName) -> bool {
        let n = name.as_str();
        if n == JOIN {
            return true;
        }
        let Ok(run) = self.0.lock() else { return false };
        let Some(run) = run.as_deref() else {
            return false;
        };
        n.strip_prefix("ganglion/")
            .and_then(|x| x.strip_prefix(run))
            .is_some_and(|x| x.starts_with('/'))
    }
}

/// Work the link thread does besides the link, set up inside the thread (ports are not `Send`)
/// and called on every wake-up.
pub type Extra = Box<dyn FnOnce() -> Result<Box<dyn FnMut()>, WireError> + Send>;

/// The link thread of one process.
pub struct Bridge {
    scope: Scope,
    /// Held by the link thread while it discovers, so services are created and admitted as one.
    gate: Arc<Mutex<()>>,
    quit: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    waker: Waker,
}

impl Bridge {
    /// Opens a Zenoh session at `endpoint` (with this side's certificates for `tls/`) and
    /// starts linking the services `run` (if known yet) and [`JOIN`]. `extra` runs in the
    /// thread too; `guard` checks what arrives (a learner's link).
    pub fn start(
        endpoint: &Endpoint,
        side: Side,
        tls: Option<&TlsFiles>,
        run: Option<&str>,
        extra: Option<Extra>,
        guard: Option<FrameGuard>,
    ) -> Result<Self, WireError> {
        let scope = Scope(Arc::new(Mutex::new(run.map(str::to_string))));
        let gate = Arc::new(Mutex::new(()));
        let quit = Arc::new(AtomicBool::new(false));
        let zcfg = zenoh_config(endpoint, side, tls)?;
        let t = LinkThread {
            scope: scope.clone(),
            tls: endpoint.is_tls(),
            gate: gate.clone(),
            quit: quit.clone(),
            name: format!(
                "ganglion-link-{}-{}",
                std::process::id(),
                super::new_run_id()
            ),
            fault: LinkFault::from_env()?,
            guard: guard.map(Arc::new),
            waker: Waker::default(),
        };
        let waker = t.waker.clone();
        let thread = super::spawn_when_ready(
            "link",
            |detail| WireError::Link {
                what: "link thread".into(),
                detail,
            },
            move |ready| t.run(zcfg, extra, ready),
        )?;
        Ok(Bridge {
            scope,
            gate,
            quit,
            thread: Some(thread),
            waker,
        })
    }

    /// Wakes the link thread: call after sending a local sample or event it carries.
    pub fn waker(&self) -> Waker {
        self.waker.clone()
    }

    /// Creates the run's services with `create` and admits them to the link, with discovery
    /// paused in between, so the link finds ours and never mirrors the other side's first.
    pub fn admit<R>(&self, run: &str, create: impl FnOnce() -> R) -> R {
        let _paused = self.gate.lock();
        let r = create();
        if let Ok(mut s) = self.scope.0.lock() {
            *s = Some(run.to_string());
        }
        r
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct LinkThread {
    scope: Scope,
    tls: bool,
    gate: Arc<Mutex<()>>,
    quit: Arc<AtomicBool>,
    name: String,
    fault: LinkFault,
    guard: Option<Arc<FrameGuard>>,
    waker: Waker,
}

impl LinkThread {
    fn run(
        self,
        zcfg: zenoh::Config,
        extra: Option<Extra>,
        ready: std::sync::mpsc::Sender<Result<(), WireError>>,
    ) {
        let setup = || -> Result<_, WireError> {
            let extra = extra.map(|e| e()).transpose()?;
            let cfg = super::config()?;
            let node = super::node_in(&self.name, &cfg)?;
            let carrier = open_carrier(&zcfg, self.tls, &self.quit)?;
            let carrier = LinkCarrier {
                inner: carrier,
                fault: self.fault.clone(),
                guard: self.guard.clone(),
                waker: self.waker.clone(),
            };
            let scope = self.scope.clone();
            let mut link =
                Link::new(node, Tunnel::new(carrier, &cfg)).with_filter(move |n| scope.admits(n));
            let wake = link.listener().map_err(iox("link wake listener"))?;
            Ok((extra, link, wake))
        };
        let (mut extra, mut link, wake) = match setup() {
            Ok(x) => {
                let _ = ready.send(Ok(()));
                x
            }
            Err(e) => {
                let _ = ready.send(Err(e));
                return;
            }
        };
        let mut discovered = Instant::now() - DISCOVER_EVERY;
        let (mut every, mut admitted) = (DISCOVER_EVERY, self.scope.run());
        while !self.quit.load(Ordering::SeqCst) {
            let _ = wake.timed_wait(|_| {}, PROPAGATE_EVERY);
            let run = self.scope.run();
            if run != admitted {
                (every, admitted) = (DISCOVER_EVERY, run);
            }
            if discovered.elapsed() >= every {
                every = (every * 3 / 2).min(DISCOVER_SETTLED);
                let _paused = self.gate.lock();
                let _ = link.discover();
                discovered = Instant::now();
            }
            let _ = link.propagate();
            if let Some(f) = extra.as_mut() {
                f();
            }
        }
    }
}

/// The Zenoh session. A client retries every [`RETRY_EVERY`] for [`JOIN_TIMEOUT`], so an actor
/// may start before its learner listens.
fn open_carrier(
    zcfg: &zenoh::Config,
    tls: bool,
    quit: &AtomicBool,
) -> Result<ZenohCarrier, WireError> {
    let t0 = Instant::now();
    loop {
        match ZenohCarrier::create(zcfg.clone()) {
            Ok(c) => return Ok(c),
            Err(e) if t0.elapsed() >= JOIN_TIMEOUT || quit.load(Ordering::SeqCst) => {
                return Err(WireError::Link {
                    what: "zenoh session".into(),
                    detail: format!(
                        "{e:?} (nothing answered within {} s{})",
                        JOIN_TIMEOUT.as_secs(),
                        if tls {
                            "; over tls/ the learner also refuses an actor whose certificate the run's CA did not sign"
                        } else {
                            ""
                        }
                    ),
                });
            }
            Err(_) => std::thread::sleep(RETRY_EVERY),
        }
    }
}

/// How often an actor tries to reach its learner.
const RETRY_EVERY: Duration = Duration::from_millis(250);
