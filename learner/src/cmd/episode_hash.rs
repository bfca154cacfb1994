//! `rollout`: one episode with zero or random actions, summarised by a bit-exact state hash.

use ganglion_common::env::EnvSpec;
use ganglion_common::rng::{Rng, derive_seed};
use serde_json::json;

ganglion_common::named_enum! {
    /// The actions of `rollout --actions`.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum Actions("actions") {
        /// Zero torque on every actuator.
        Zero = "zero",
        /// Uniform in the control range, seeded by the episode's seed.
        Random = "random",
    }
}

/// FNV-1a over the bits of every f32 it is fed.
struct BitHash(u64);

impl BitHash {
    fn feed(&mut self, xs: &[f32]) {
        for x in xs {
            for b in x.to_bits().to_le_bytes() {
                self.0 = (self.0 ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3);
            }
        }
    }
}

pub fn run(spec: EnvSpec, seed: u64, actions: Actions, as_json: bool) -> anyhow::Result<()> {
    let kind = spec.kind;
    let mut env = spec.make();
    env.reset(seed);
    let mut rng = Rng::new(derive_seed(seed, &[0x4143_5453]));
    let mut hash = BitHash(0xCBF2_9CE4_8422_2325);
    let mut poses = Vec::new();
    let mut action = vec![0.0f32; env.action_dim()];
    let mut ret = 0.0f64;
    hash.feed(env.obs());
    let outcome = loop {
        if let Actions::Random = actions {
            for (i, a) in action.iter_mut().enumerate() {
                *a = rng.uniform(env.action_low()[i] as f64, env.action_high()[i] as f64) as f32;
            }
        }
        let out = env.step(&action)?;
        ret += out.reward as f64;
        hash.feed(env.obs());
        hash.feed(&[out.reward]);
        env.link_poses(&mut poses);
        for p in &poses {
            hash.feed(&p.pos);
            hash.feed(&p.rot);
        }
        if let Some(outcome) = out.ending() {
            break outcome.name();
        }
    };
    let hash = format!("{:016x}", hash.0);
    if as_json {
        let j = json!({"env": kind.name(), "obs": spec.obs.name(), "seed": seed, "steps": env.t(), "return": ret, "outcome": outcome, "hash": hash});
        println!("{j}");
    } else {
        println!(
            "{kind} seed {seed}: {} steps, return {ret:.4}, {outcome}, hash {hash}",
            env.t()
        );
    }
    Ok(())
}
