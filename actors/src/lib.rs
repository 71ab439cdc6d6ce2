//! sayzen's actors: thin zenoh shells around the pure crates (receive, call, publish), and
//! the commands of the `sayzen` binary that launch them.

pub mod bus;
pub mod cli;
pub mod client;
pub mod eval_workers;
pub mod foxglove_ws;
pub mod net;
pub mod plan_cli;
pub mod plan_log;
pub mod planner_actor;
pub mod record_cli;
pub mod recorder_actor;
pub mod sim_actor;
pub mod skills_actor;
pub mod stack;
