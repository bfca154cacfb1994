//! `train`'s network flags: the live view and the remote actors' endpoint. One struct, so the
//! command line, `TrainArgs` and the tests name them in one place.

use crate::live::LiveArgs;
use ganglion_rollout::RolloutShape;
use ganglion_wire as wire;
use std::path::PathBuf;

#[derive(clap::Args, Clone, Debug, Default)]
pub struct NetArgs {
    #[command(flatten)]
    pub live: LiveArgs,
    /// Open the run's services to actors on other hosts (Zenoh, through iceoryx2's link):
    /// tls/ADDR:PORT with --tls, which admits only actors holding a certificate of the run's
    /// CA, or tcp/ADDR:PORT on loopback. Actor K joins with
    /// `ganglion-actor --connect tls/HOST:PORT --tls DIR/actor-K --actor-id K`.
    #[arg(long, value_name = "tls/ADDR:PORT")]
    pub listen: Option<String>,
    /// The learner's certificate folder for a tls/ --listen: DIR/learner of
    /// `ganglion-learner keys --out DIR` (ca.pem, cert.pem, key.pem).
    #[arg(long, value_name = "DIR", requires = "listen")]
    pub tls: Option<PathBuf>,
    /// Allow a plain tcp/ --listen off loopback: unencrypted, and anyone who reaches the port
    /// can join the run. Without it such an address is refused.
    #[arg(long, requires = "listen")]
    pub insecure_network: bool,
    /// Re-simulate this share of the actors' rollouts, drawn at random, from the learner's
    /// env cursors and the rollouts' actions; one whose observations, rewards or done flags
    /// differ in any bit is refused and its actor restarted [default: 0.02 with --listen,
    /// else 0].
    #[arg(long, value_name = "FRACTION",
          value_parser = crate::cli::ranged("--verify-rollouts", ganglion_common::knob::cmd::VERIFY_FRACTION))]
    pub verify_rollouts: Option<f64>,
}

/// `--verify-rollouts` when given, else 0.02 for a run that admits remote actors and 0 for
/// one whose actors are its own children.
pub const REMOTE_VERIFY: f64 = 0.02;

impl NetArgs {
    pub fn verify_fraction(&self) -> f64 {
        self.verify_rollouts.unwrap_or(match self.listen {
            Some(_) => REMOTE_VERIFY,
            None => 0.0,
        })
    }
}

/// Where `--listen` opens the run, checked before anything of the run is written.
pub struct Opening {
    pub endpoint: wire::Endpoint,
    pub tls: Option<wire::TlsFiles>,
}

impl Opening {
    /// `--listen`'s endpoint and certificates, if given, after the rules of [`wire::TlsFiles::for_link`].
    pub fn of(net: &NetArgs) -> anyhow::Result<Option<Self>> {
        let Some(at) = &net.listen else {
            return Ok(None);
        };
        let (endpoint, tls) =
            wire::TlsFiles::link("--listen", at, net.tls.as_deref(), net.insecure_network)?;
        Ok(Some(Opening { endpoint, tls }))
    }

    /// What the learner's link opens, with what joining actors learn and the shape of one
    /// slot's rollout, which its guard admits.
    pub fn listen(self, join: wire::JoinInfo, rollout: RolloutShape) -> wire::Listen {
        wire::Listen {
            endpoint: self.endpoint,
            tls: self.tls,
            join,
            rollout,
        }
    }
}
