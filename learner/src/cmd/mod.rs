//! The offline commands: each reads a run folder, a checkpoint or a recording and prints.

pub mod bench;
pub mod describe;
pub mod episode_hash;
pub mod eval;
pub mod keys;
pub mod replay;
pub mod transfer;
