//! `train`'s network flags: the live view and the remote actors' endpoint. One struct, so the
//! command line, `TrainArgs` and the tests name them in one place.

use crate::live::LiveArgs;
use ganglion_wire as wire;

#[derive(clap::Args, Clone, Debug, Default)]
pub struct NetArgs {
    #[command(flatten)]
    pub live: LiveArgs,
    /// Open the run's services to actors on other hosts at tcp/ADDR:PORT (Zenoh, through
    /// iceoryx2's link): `ganglion-actor --connect tcp/HOST:PORT --actor-id K` joins.
    #[arg(long, value_name = "tcp/ADDR:PORT")]
    pub listen: Option<String>,
}

/// What `--listen` opens, if given: its endpoint and what joining actors learn.
pub fn listen(
    net: &NetArgs,
    join: impl FnOnce() -> wire::JoinInfo,
) -> anyhow::Result<Option<wire::Listen>> {
    let Some(at) = &net.listen else {
        return Ok(None);
    };
    let endpoint: wire::Endpoint = at
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--listen {e}"))?;
    Ok(Some(wire::Listen {
        endpoint,
        join: join(),
    }))
}
