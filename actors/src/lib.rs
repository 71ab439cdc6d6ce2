//! sayzen's actors: thin zenoh shells around the pure crates (receive, call, publish), and
//! the commands of the `sayzen` binary that launch them.
//!
//! Layers, each importing only those below it:
//! - [`cmd`]: the command line, one module per group of commands;
//! - [`stack`], [`eval`](cmd) workers: several actors in one process;
//! - the actors ([`sim_actor`], [`skills_actor`], [`planner_actor`], [`recorder_actor`])
//!   and the clients ([`client`] of the planner, [`goal_client`] of the skills,
//!   [`replayer`], [`foxglove_ws`]);
//! - [`bus`] (typed messages on zenoh), [`net`] (the zenoh flags), [`plan_log`].

pub mod bus;
pub mod client;
pub mod cmd;
pub mod foxglove_ws;
pub mod goal_client;
pub mod net;
pub mod plan_log;
pub mod planner_actor;
pub mod recorder_actor;
pub mod replayer;
pub mod sim_actor;
pub mod skills_actor;
pub mod stack;
