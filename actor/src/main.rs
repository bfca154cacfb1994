//! ganglion-actor: the actor process, which simulates robots and runs policy inference.
//!
//! Actors are started by `ganglion-learner train` and exchange rollouts and weights with it
//! over iceoryx2 shared memory. That pipeline arrives with issue 4; until then this binary
//! only reports its version and says so.

use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "ganglion-actor",
    version,
    about = "Actor process of a ganglion training run (started by ganglion-learner train)"
)]
struct Cli {}

fn main() -> ExitCode {
    let _ = Cli::parse();
    eprintln!(
        "error: ganglion-actor has nothing to join yet: the actor/learner pipeline is not built"
    );
    ExitCode::from(2)
}
