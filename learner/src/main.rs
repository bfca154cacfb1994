//! ganglion-learner: the learner process and the user's command line.
//!
//! This binary is glue: it parses the command line and dispatches one function per
//! subcommand: the training process and the offline commands of the `ganglion_learner`
//! library, and the sweeps of `ganglion-experiment`.

use clap::parser::ValueSource;
use clap::{ArgMatches, CommandFactory, FromArgMatches, Parser, Subcommand};
use ganglion_common::knob::cmd as ranges;
use ganglion_common::run::RecordMode;
use ganglion_common::run::ppo as config;
use ganglion_experiment as experiment;
use ganglion_learner::cli::{EnvArgs, PolicyArgs, parse_name, ranged};
use ganglion_learner::cmd::{bench, describe, episode_hash as rollout, eval, keys, replay};
use ganglion_learner::live;
use ganglion_learner::train::{self, args as train_args, endpoints as net};
use std::path::PathBuf;
use std::process::ExitCode;
use train_args::{Flag, TrainArgs};

#[derive(Parser)]
#[command(
    name = "ganglion-learner",
    version = version_line(),
    about = "Train, inspect and benchmark structured robot policies"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--version`'s line: the version and the git revision the binary was built from, which
/// `experiment` reads from the binaries it pins ("0.1.0 (revision <hash>)").
fn version_line() -> &'static str {
    static LINE: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    LINE.get_or_init(|| {
        format!(
            "{} (revision {})",
            ganglion_common::VERSION,
            ganglion_common::REVISION
        )
    })
}

#[derive(Subcommand)]
enum Command {
    /// Train a policy with PPO and write metrics and checkpoints into a run folder.
    ///
    /// The defaults train the paper's method (individual features, linear per-joint heads,
    /// k = 4) on the PR2 reach task for 1M steps, with 2 actor processes of 4 envs each.
    /// Ctrl-C checkpoints, stops the actors and exits 0; `--resume` continues from there.
    Train {
        #[command(flatten)]
        env: EnvArgs,
        #[command(flatten)]
        policy: PolicyArgs,
        /// Env steps to train for, rounded up to whole iterations [default: 1000000; with
        /// --resume, the run's own total].
        #[arg(long)]
        steps: Option<u64>,
        /// Run seed: weights, env episodes and action noise all derive from it.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Run folder (default recordings/<env>-<policy>-k<K>-<UTC time>/).
        #[arg(long)]
        run_dir: Option<PathBuf>,
        /// Actor processes collecting over iceoryx2; 0 collects in this process.
        #[arg(long, default_value_t = 2)]
        actors: usize,
        /// Envs per actor process (with --actors N > 0 the run has N × E envs).
        #[arg(long, default_value_t = 4)]
        envs_per_actor: usize,
        /// Envs stepped together in-process (--actors 0) [default: 8].
        #[arg(long)]
        envs: Option<usize>,
        /// `auto` starts the actors; `none` starts none and waits for
        /// `ganglion-actor --run-dir D --actor-id K`, one per slot, started by hand.
        #[arg(long, default_value = "auto", value_parser = ["auto", "none"])]
        spawn: String,
        /// Continue the run in --run-dir from its newest checkpoint, with its config.toml: a
        /// flag that contradicts it (env, obs, robot, policy, k, head, seed, actors, envs,
        /// record) is refused, naming the flag; --steps sets a new total.
        #[arg(long)]
        resume: bool,
        /// Which episodes every collector records to MCAP in <run>/episodes/: all, none or
        /// every=N.
        #[arg(long, default_value = "all", value_parser = parse_name::<RecordMode>)]
        record: RecordMode,
        /// Recording files rotate at this size, MiB.
        #[arg(long, default_value_t = 256)]
        rotate_mib: u64,
        /// A run's config.toml to repeat ([run] and [ppo] tables; flags given here override
        /// it), or a TOML file of PPO settings alone (keys as in its [ppo] table).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The learning-rate schedule, over the --config file's `lr_schedule`: linear (to 0
        /// at the end), adaptive (NerveNet's rule on the batch KL, steering to `target_kl`)
        /// or constant [default: linear].
        #[arg(long, value_parser = parse_name::<config::LrSchedule>)]
        lr_schedule: Option<config::LrSchedule>,
        /// End with one JSON summary line on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        net: net::NetArgs,
    },
    /// Evaluate a checkpoint with the deterministic mean action on fresh seeds.
    Eval {
        /// A checkpoint written by train (checkpoints/ckpt-*.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Episodes to run.
        #[arg(long, default_value_t = 100, value_parser = ranged("--episodes", ranges::EPISODES))]
        episodes: usize,
        /// Seed of the evaluation episodes (distinct from every training stream).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Record every evaluation episode to MCAP files in this folder (eval-*.mcap).
        #[arg(long, value_name = "DIR")]
        record: Option<PathBuf>,
        /// Run the policy on this robot file instead (zero-shot transfer to a robot with the
        /// same node types, e.g. centipede4 → centipede8; per-joint policies are refused).
        #[arg(long)]
        robot: Option<PathBuf>,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        live: live::LiveArgs,
    },
    /// Print a robot's joint graph, observation layout and action bounds, and with --policy
    /// the policy's exact parameter counts.
    Describe {
        #[command(flatten)]
        env: EnvArgs,
        /// With --policy, also the policy's exact parameter counts.
        #[command(flatten)]
        policy: PolicyArgs,
        /// Print one JSON object on one line instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Read recordings: a summary per weights version, one episode's steps, bit-exact
    /// verification by re-simulation, or a repaired copy of a truncated or damaged file.
    Replay(replay::ReplayArgs),
    /// Make the certificates of a run's mutual-TLS link: a CA, and one folder per role
    /// (DIR/learner, DIR/actor-K) holding ca.pem, cert.pem and its own key.pem (mode 0600).
    ///
    /// `train --listen tls/ADDR:PORT --tls DIR/learner` admits only actors started with
    /// `--tls DIR/actor-K` of the same CA; copy each actor's folder alone to its host.
    Keys(keys::KeysArgs),
    /// Run the paper's sweep (every k × seed × {mlp, nervenet, individual --head mlp,
    /// individual}) through the normal pipeline, resumably, then write its report.
    Experiment(experiment::ExperimentArgs),
    /// Rebuild a sweep's report.md, results.csv and curves.csv from its folder, or with
    /// --cross, print the table of each claim's verdict across lr schedules and rules.
    Report {
        /// The sweep folder (`experiment --out`).
        #[arg(required_unless_present = "cross")]
        dir: Option<PathBuf>,
        /// Pairs of sweep folders of one task, `LINEAR,ADAPTIVE` (repeatable): prints a
        /// markdown table of every claim's verdict under each schedule and rule, with
        /// **robust** where all four agree.
        #[arg(long, value_delimiter = ',', num_args = 1, conflicts_with = "dir")]
        cross: Vec<PathBuf>,
    },
    /// Measure speed: `bench sim`, `bench policy`, `bench ipc`, `bench train`.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Run one episode with zero or random actions and print its return and a state hash.
    ///
    /// The hash covers every observation and link pose of the episode, bit for bit, so two runs
    /// with the same seed print the same hash in any process.
    Rollout {
        #[command(flatten)]
        env: EnvArgs,
        /// Episode seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Actions: `zero`, or `random` (uniform in the control range, seeded by --seed).
        #[arg(long, default_value = "random", value_parser = parse_name::<rollout::Actions>)]
        actions: rollout::Actions,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Microseconds per 0.01 s physics substep (the env step, and the physics alone) and env
    /// steps per second, on one thread.
    Sim {
        /// Env steps per repeat, at least.
        #[arg(long, default_value_t = 1000, value_parser = ranged("--steps", ranges::BENCH_STEPS))]
        steps: usize,
        /// Repeats; the median and the minimum are reported.
        #[arg(long, default_value_t = 5, value_parser = ranged("--repeats", ranges::REPEATS))]
        repeats: usize,
        /// Seconds per repeat, at least (0: just --steps, and one physics rollout).
        #[arg(long, default_value_t = 1.0, value_parser = ranged("--seconds", ranges::SECONDS))]
        seconds: f64,
        /// Physics substeps per rollout from the initial state, random controls held for 5.
        #[arg(long, default_value_t = 20_000, value_parser = ranged("--substeps", ranges::SUBSTEPS))]
        substeps: usize,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
    /// Per policy (k = 64 and 4, pr2): inference µs for 8 envs, seconds and GFLOP/s of one PPO
    /// update of 2048 samples, against faer's GFLOP/s on one large matmul.
    Policy {
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
    /// Latency of one weights broadcast over iceoryx2, from the learner's publish to an
    /// actor's use (median over repeats).
    Ipc {
        /// Parameters in the broadcast.
        #[arg(long, default_value_t = 100_000, value_parser = ranged("--floats", ranges::FLOATS))]
        floats: usize,
        /// Broadcasts to time.
        #[arg(long, default_value_t = 200, value_parser = ranged("--repeats", ranges::REPEATS))]
        repeats: usize,
        /// Through iceoryx2's Zenoh link instead, to a child process in another iceoryx2
        /// domain over TCP loopback: what remote actors see.
        #[arg(long)]
        link: bool,
        /// The actor's end of `--link` (started by it): connect to this endpoint.
        #[arg(long, hide = true, requires = "link_run")]
        link_peer: Option<String>,
        /// The run id the `--link-peer` end subscribes to.
        #[arg(long, hide = true)]
        link_run: Option<String>,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
    /// End-to-end steps/s of `train` (pr2, individual k=4, 8 envs): in-process, one actor
    /// with 8 envs and two actors with 4, with the CPU utilisation of each.
    Train {
        /// PPO iterations of 2048 steps to time per mode.
        #[arg(long, default_value_t = 20, value_parser = ranged("--iterations", ranges::ITERATIONS))]
        iterations: usize,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
}

/// `train`'s options, each marked with whether it was typed on the command line, so that
/// only those override a `--config` file.
fn train_args(c: Command, matches: &ArgMatches) -> anyhow::Result<TrainArgs> {
    let m = matches
        .subcommand_matches("train")
        .ok_or_else(|| anyhow::anyhow!("train: no parsed arguments"))?;
    let Command::Train {
        env,
        policy,
        steps,
        seed,
        run_dir,
        actors,
        envs_per_actor,
        envs,
        spawn,
        resume,
        record,
        rotate_mib,
        config,
        lr_schedule,
        json,
        net,
    } = c
    else {
        anyhow::bail!("not the train command");
    };
    let defaults = policy.spec();
    Ok(TrainArgs {
        env: Flag {
            value: env.kind(),
            given: env.env.is_some(),
        },
        robot: env.robot,
        obs: env.obs,
        policy: Flag::or(policy.policy, defaults.kind),
        feature_dim: Flag::or(policy.feature_dim, defaults.k),
        head: Flag::or(policy.head, defaults.head),
        head_sharing: Flag::or(policy.head_sharing, defaults.sharing),
        steps,
        seed: flag(m, "seed", seed),
        run_dir,
        actors: flag(m, "actors", actors),
        envs,
        envs_per_actor: flag(m, "envs_per_actor", envs_per_actor),
        spawn: spawn == "auto",
        resume,
        record: flag(m, "record", record),
        rotate_mib: flag(m, "rotate_mib", rotate_mib),
        config,
        lr_schedule,
        json,
        net,
    })
}

/// The value of the flag `id` of `m` and whether it was given on the command line (clap's
/// default does not count).
fn flag<T>(m: &ArgMatches, id: &str, value: T) -> Flag<T> {
    Flag {
        value,
        given: m.value_source(id) == Some(ValueSource::CommandLine),
    }
}

fn run(cli: Cli, matches: &ArgMatches) -> anyhow::Result<()> {
    match cli.command {
        c @ Command::Train { .. } => train::run(train_args(c, matches)?),
        Command::Eval {
            checkpoint,
            episodes,
            seed,
            record,
            robot,
            json,
            live,
        } => eval::run(eval::EvalArgs {
            checkpoint: &checkpoint,
            episodes,
            seed,
            record: record.as_deref(),
            robot: robot.as_deref(),
            json,
            live: &live,
        }),
        Command::Describe { env, policy, json } => describe::run(
            env.spec()?,
            policy.policy.is_some().then(|| policy.spec()),
            json,
        ),
        Command::Bench {
            what:
                BenchWhat::Sim {
                    steps,
                    repeats,
                    seconds,
                    substeps,
                    json,
                },
        } => bench::sim(
            bench::SimBench {
                steps,
                repeats,
                seconds,
                substeps,
            },
            json,
        ),
        Command::Bench {
            what: BenchWhat::Policy { json },
        } => bench::policy(json),
        Command::Bench {
            what: BenchWhat::Train { iterations, json },
        } => bench::train(iterations, json),
        Command::Bench {
            what:
                BenchWhat::Ipc {
                    floats,
                    repeats,
                    link,
                    link_peer,
                    link_run,
                    json,
                },
        } => match (link_peer, link_run) {
            (Some(at), Some(run)) => bench::ipc_link_peer(&at, &run, floats),
            _ if link => bench::ipc_link(floats, repeats, json),
            _ => bench::ipc(floats, repeats, json),
        },
        Command::Rollout {
            env,
            seed,
            actions,
            json,
        } => rollout::run(env.spec()?, seed, actions, json),
        Command::Experiment(a) => experiment::experiment(a),
        Command::Report { dir: Some(dir), .. } => experiment::report(&dir),
        Command::Report { cross, .. } => experiment::cross_schedule(&cross),
        Command::Replay(a) => replay::run(a),
        Command::Keys(a) => keys::run(a),
    }
}

fn main() -> ExitCode {
    // Output piped into `head` ends quietly, as in other command-line tools.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let matches = Cli::command()
        .try_get_matches()
        .unwrap_or_else(|e| usage_error(e));
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| usage_error(e));
    match run(cli, &matches) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// A command-line error as one line on stderr, exit 2 (help and `--version` print as clap
/// prints them, exit 0).
fn usage_error(e: clap::Error) -> ! {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        e.exit();
    }
    // A value our parser refused already names its flag (`--steps 0 is out of range [1, …]`),
    // as a bad config knob does: that line alone.
    if e.kind() == ErrorKind::ValueValidation
        && let Some(reason) = std::error::Error::source(&e).map(|s| s.to_string())
        && reason.starts_with("--")
    {
        eprintln!("error: {reason}");
        std::process::exit(2);
    }
    // clap's message, its lines up to the usage joined into one (a missing argument's name and
    // the possible values are on lines of their own), its tips left out.
    let text = e.render().to_string();
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.is_empty() && !l.starts_with("Usage:"))
        .filter(|l| !l.starts_with("tip:"))
        .collect();
    let line = if parts.is_empty() {
        "error: bad command line".to_string()
    } else {
        parts.join(" ")
    };
    eprintln!("{line} (see --help)");
    std::process::exit(2);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(argv: &[&str]) -> TrainArgs {
        let m = Cli::command()
            .try_get_matches_from([&["ganglion-learner", "train"], argv].concat())
            .expect("parses");
        let cli = Cli::from_arg_matches(&m).expect("a train command line");
        train_args(cli.command, &m).expect("train")
    }

    #[test]
    fn only_flags_typed_on_the_command_line_are_given() {
        let none = parse(&[]);
        let given = |a: &TrainArgs| {
            [
                a.env.given,
                a.policy.given,
                a.feature_dim.given,
                a.head.given,
                a.seed.given,
                a.actors.given,
                a.envs_per_actor.given,
                a.record.given,
                a.rotate_mib.given,
            ]
        };
        assert_eq!(given(&none), [false; 9]);
        assert_eq!((none.seed.value, none.actors.value), (1, 2));
        // Typing a default value still counts as given: it overrides the file.
        let all = parse(&[
            "--env",
            "pr2",
            "--policy",
            "mlp",
            "--feature-dim",
            "8",
            "--head",
            "mlp",
            "--seed",
            "1",
            "--actors",
            "2",
            "--envs-per-actor",
            "3",
            "--record",
            "none",
            "--rotate-mib",
            "9",
        ]);
        assert_eq!(given(&all), [true; 9]);
        assert_eq!((all.feature_dim.value, all.envs_per_actor.value), (8, 3));
    }
}
