//! `bench`: the speed figures the issues quote, as medians over repeats from one run.

mod ipc;
mod ipc_link;
mod policy;
mod sim;
mod train;

pub use ipc::ipc;
pub use ipc_link::{ipc_link, ipc_link_peer};
pub use policy::policy;
pub use sim::{SimBench, sim};
pub use train::train;

/// The median of `xs` (the upper one of an even count).
pub(crate) fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}
