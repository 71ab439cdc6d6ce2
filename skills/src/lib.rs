//! sayzen's skills: the instruction encoder, the model cache, demonstrations from the
//! scripted experts, and the language-conditioned policy networks with their training.

pub mod condition;
pub mod conv;
pub mod data;
pub mod encoder;
pub mod error;
pub mod features;
pub mod goal;
pub mod models;
pub mod nets;
pub mod params;
pub mod pipeline;
pub mod plot;
pub mod policy;
pub mod rollout;
pub mod runner;
pub mod train;
pub mod value;

#[cfg(test)]
mod tests;
