//! ganglion-learner: the learner process and the user's command line.
//!
//! This binary is glue: it parses the command line, dispatches one function per subcommand
//! and prints. The robots, envs and everything else live in `ganglion-common`.

mod bench;
mod describe;
mod rollout;

use clap::{Parser, Subcommand};
use ganglion_common::env::EnvKind;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "ganglion-learner",
    version,
    about = "Train, inspect and benchmark structured robot policies"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a robot's joint graph, observation layout and action bounds.
    Describe {
        /// The task: pr2 or centipede.
        #[arg(long, value_parser = parse_env)]
        env: EnvKind,
        /// Print one JSON object on one line instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Measure simulation speed (`bench sim`).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Run one episode with zero or random actions and print its return and a state hash.
    ///
    /// The hash covers every observation and link pose of the episode, bit for bit, so two runs
    /// with the same seed print the same hash in any process.
    Rollout {
        /// The task: pr2 or centipede.
        #[arg(long, value_parser = parse_env)]
        env: EnvKind,
        /// Episode seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Actions: `zero`, or `random` (uniform in the control range, seeded by --seed).
        #[arg(long, default_value = "random")]
        actions: rollout::Actions,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Microseconds per 0.01 s physics substep and env steps per second, on one thread.
    Sim {
        /// Env steps per repeat.
        #[arg(long, default_value_t = 4000)]
        steps: usize,
        /// Repeats; the median is reported.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
}

fn parse_env(s: &str) -> Result<EnvKind, String> {
    s.parse()
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Describe { env, json } => describe::run(env, json),
        Command::Bench {
            what:
                BenchWhat::Sim {
                    steps,
                    repeats,
                    json,
                },
        } => bench::sim(steps, repeats, json),
        Command::Rollout {
            env,
            seed,
            actions,
            json,
        } => rollout::run(env, seed, actions, json),
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
