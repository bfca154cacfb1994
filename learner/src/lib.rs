//! ganglion-learner's library: the training process and the offline commands, which the
//! `ganglion-learner` binary (`main.rs`) dispatches to.
//!
//! - [`train`]: `train`, the learner process: its command line, the PPO update, the training
//!   loop, and the pipeline of actor processes it supervises;
//! - [`cmd`]: the offline commands: `eval`, `transfer`, `replay`, `describe`, `rollout` and
//!   `bench`;
//! - [`cli`]: the flags several subcommands share (task, policy, ranged numbers);
//! - [`live`]: the Foxglove live view that `train` and `eval` can serve.
//!
//! The sweeps (`experiment`, `report`) are the `ganglion-experiment` crate.

pub mod cli;
pub mod cmd;
pub mod live;
pub mod train;
