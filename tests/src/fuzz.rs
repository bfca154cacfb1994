//! A rogue peer on a learner's link: it connects as a remote actor's link would, reads the
//! learner's offers and announcements, and sends mutated frames of four kinds (join,
//! announcement, status beat, rollout): random bytes, truncations, wrong lengths, wrong layout
//! versions, other runs and slots. Every one is made to fail a structural check, so the learner
//! must refuse and count each.

use ganglion_wire::{ActorStatus, LAYOUT_VERSION, RolloutHeader};
use iceoryx2::prelude::ipc;
use iceoryx2::service::Service;
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2::service::service_name::ServiceName;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link_backend::service_description::{ServiceDescriptor, ServiceTypes};
use iceoryx2_link_carrier::{Announcement, Carrier, Channel, Frame};
use std::time::{Duration, Instant};

/// A small deterministic generator (splitmix64), so a failing fuzz run can be replayed.
pub struct Mutator(u64);

impl Mutator {
    pub fn new(seed: u64) -> Self {
        Mutator(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next_u64() as u8).collect()
    }

    /// Random bytes, fewer than `max`.
    fn random(&mut self, max: usize) -> Vec<u8> {
        let n = self.below(max);
        self.bytes(n)
    }

    /// A `u32` other than `not`.
    fn other_u32(&mut self, not: u32) -> u32 {
        not.wrapping_add(1 + self.below(u32::MAX as usize - 1) as u32)
    }
}

fn bytes_of<T: Copy>(t: &T) -> Vec<u8> {
    // SAFETY: `T` is one of the wire's `#[repr(C)]` integer structs, without padding.
    unsafe { std::slice::from_raw_parts((t as *const T).cast::<u8>(), size_of::<T>()) }.to_vec()
}

/// What the rogue knows of the run it attacks, from the learner's offers and announcement.
pub struct Target {
    pub run_id: String,
    pub slots: usize,
    /// One slot's rollout: its header (slot 0) and floats.
    pub rollout: (RolloutHeader, usize),
    pub announcement: Vec<u8>,
    join: ServiceDescriptor,
    status: ServiceDescriptor,
    rollouts: ServiceDescriptor,
}

/// Mutated frames of each kind, each one refused by a structural check.
impl Target {
    pub fn rollout_frame(&self, m: &mut Mutator) -> Vec<u8> {
        let (good, floats) = self.rollout;
        let actor = m.below(self.slots) as u32;
        let good = RolloutHeader {
            actor,
            first_env: actor * good.n_envs,
            ..good
        };
        let with = |h: RolloutHeader, floats: usize| {
            let mut b = bytes_of(&h);
            b.resize(b.len() + 4 * floats, 0);
            b
        };
        // Mostly short frames; one in 16 as long as a real rollout.
        let short = |m: &mut Mutator| match m.below(16) {
            0 => floats,
            _ => m.below(64),
        };
        match m.below(6) {
            0 => m.random(4096),
            // Cut before the header ends, or with fewer floats than the header says.
            1 => {
                let full = size_of::<RolloutHeader>() + 4 * floats;
                let cut = match m.below(16) {
                    0 => m.below(full),
                    _ => m.below(full.min(8192)),
                };
                let mut b = with(good, 0);
                b.resize(cut, 0);
                b
            }
            2 => with(good, m.below(floats.min(4096))),
            3 => with(
                RolloutHeader {
                    len: good.len + 1 + m.below(1000) as u64,
                    ..good
                },
                short(m),
            ),
            4 => with(
                RolloutHeader {
                    layout_version: m.other_u32(LAYOUT_VERSION),
                    ..good
                },
                short(m),
            ),
            _ => with(
                RolloutHeader {
                    actor: (self.slots + m.below(1000)) as u32,
                    ..good
                },
                short(m),
            ),
        }
    }

    pub fn status_frame(&self, m: &mut Mutator) -> Vec<u8> {
        let good = ActorStatus {
            run_tag: ganglion_wire::run_tag(&self.run_id),
            actor: m.below(self.slots) as u32,
            layout_version: LAYOUT_VERSION,
            ..ActorStatus::default()
        };
        let n = size_of::<ActorStatus>();
        match m.below(5) {
            0 => m.random(4 * n),
            1 => bytes_of(&good)[..m.below(n)].to_vec(),
            2 => {
                let mut b = bytes_of(&good);
                b.extend(m.random(64));
                b.push(0);
                b
            }
            3 => bytes_of(&ActorStatus {
                layout_version: m.other_u32(LAYOUT_VERSION),
                ..good
            }),
            _ => bytes_of(&ActorStatus {
                run_tag: good.run_tag ^ (1 << m.below(64)),
                ..good
            }),
        }
    }

    /// The learner's announcement, cut, flipped, or as random bytes: the learner takes none.
    pub fn join_frame(&self, m: &mut Mutator) -> Vec<u8> {
        let a = &self.announcement;
        match m.below(3) {
            0 => m.random(4096),
            1 => a[..m.below(a.len())].to_vec(),
            _ => {
                let mut b = a.clone();
                let i = m.below(b.len());
                b[i] ^= 1 << m.below(8);
                b
            }
        }
    }

    /// Offer number `i`: a service outside the run, a run service that does not exist, or one
    /// of the run's services with other types and another hash. Each has a hash of its own, as
    /// a carrier holds one offer per hash.
    pub fn offer(&self, i: usize, m: &mut Mutator) -> ServiceDescriptor {
        let name = |n: String| ServiceName::new(&n).expect("a valid service name");
        let hash = |n: &ServiceName| {
            ServiceHash::new::<<ipc::Service as Service>::ServiceNameHasher>(
                n,
                MessagingPattern::PublishSubscribe,
            )
        };
        let mut d = [&self.rollouts, &self.status][m.below(2)].clone();
        match i % 3 {
            0 => d.name = name(format!("fuzz/{i}")),
            1 => d.name = name(format!("ganglion/{}/fuzz-{i}", self.run_id)),
            _ => {
                if let ServiceTypes::PublishSubscribe(t) = &mut d.types {
                    t.user_header.size += 1 + m.below(64);
                }
                d.hash = hash(&name(format!("fuzz-hash/{i}")));
                return d;
            }
        }
        d.hash = hash(&d.name);
        d
    }
}

/// One slot's rollout shape in the run whose `config.toml` is `config`, as an actor finds it.
fn slot_shape(config: &str) -> ganglion_rollout::RolloutShape {
    let f = ganglion_common::run::RunFile::from_toml(config, "the announced config.toml")
        .expect("the run's config.toml");
    let env = f.env_spec().expect("the run's task").make();
    ganglion_rollout::RolloutShape {
        n_envs: f.run.envs_per_actor(),
        n_steps: f.run.steps_per_env,
        obs_dim: env.layout().dim,
        n_act: env.action_dim(),
    }
}

/// The rogue: a Zenoh carrier connected to the learner's endpoint.
pub struct Rogue {
    carrier: ZenohCarrier,
}

/// Frames sent so far, by kind: join, announcement, status, rollout.
pub type Sent = [u64; 4];

impl Rogue {
    /// Connects to `at` (`tcp/HOST:PORT`) and waits up to `within` for the learner's offers
    /// and its first announcement.
    pub fn connect(at: &str, within: Duration) -> (Rogue, Target) {
        let mut c = zenoh::Config::default();
        for (k, v) in [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            ("scouting/gossip/enabled", "false".into()),
            ("listen/endpoints", "[]".into()),
            ("connect/endpoints", format!("[\"{at}\"]")),
            // Frames wait for room in the session's queue instead of being dropped there, so
            // every frame sent reaches the learner to be counted.
            (
                "qos/publication",
                r#"[{key_exprs: ["iox2/**"], config: {congestion_control: "block"}}]"#.into(),
            ),
        ] {
            c.insert_json5(k, &v).expect("a zenoh config key");
        }
        let carrier = ZenohCarrier::create(c).expect("the rogue reaches the learner");
        let mut rogue = Rogue { carrier };
        let target = rogue.learn(within);
        (rogue, target)
    }

    fn learn(&mut self, within: Duration) -> Target {
        let t0 = Instant::now();
        let find = |c: &ZenohCarrier, end: &str| {
            let mut found = None;
            let _ = c.offers(&mut |o| {
                if o.descriptor.name.as_str().ends_with(end) {
                    found = Some(o.descriptor);
                }
            });
            found
        };
        let (join, status, rollouts) = loop {
            let f = (
                find(&self.carrier, "ganglion/join"),
                find(&self.carrier, "/status"),
                find(&self.carrier, "/rollouts"),
            );
            if let (Some(j), Some(s), Some(r)) = f {
                break (j, s, r);
            }
            assert!(t0.elapsed() < within, "the learner's offers did not come");
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut ch = self.carrier.open_channel(&join).expect("join channel");
        let announcement = loop {
            if let Ok(Some(b)) = ch.receive(|b| b.to_vec()) {
                break b;
            }
            assert!(t0.elapsed() < within, "the learner announced nothing");
            std::thread::sleep(Duration::from_millis(20));
        };
        let info: ganglion_wire::JoinInfo =
            serde_json::from_slice(&announcement).expect("the learner's announcement");
        let slots = info.incarnations.len();
        let shape = slot_shape(&info.config);
        let header =
            RolloutHeader::new(ganglion_wire::run_tag(&info.run_id), 0, (0, 0), 0, 0, shape);
        Target {
            run_id: info.run_id,
            slots,
            rollout: (header, shape.len()),
            announcement,
            join,
            status,
            rollouts,
        }
    }

    /// Sends `n` mutated frames of each channel kind and offers `n` mutated services; returns
    /// what it sent.
    pub fn send_window(&mut self, t: &Target, n: usize, offers: usize, m: &mut Mutator) -> Sent {
        let mut sent = [0; 4];
        for (k, d, make) in [
            (
                0,
                &t.join,
                Target::join_frame as fn(&Target, &mut Mutator) -> Vec<u8>,
            ),
            (2, &t.status, Target::status_frame),
            (3, &t.rollouts, Target::rollout_frame),
        ] {
            let mut ch = self.carrier.open_channel(d).expect("a channel");
            for _ in 0..n {
                let bytes = make(t, m);
                ch.send(Frame {
                    header: &[],
                    payload: &bytes,
                })
                .expect("a frame sent");
                sent[k] += 1;
            }
        }
        for _ in 0..offers {
            let i = m.below(1 << 40);
            let descriptor = t.offer(i, m);
            self.carrier
                .announce(Announcement::Offered { descriptor })
                .expect("an offer");
            sent[1] += 1;
        }
        sent
    }
}
