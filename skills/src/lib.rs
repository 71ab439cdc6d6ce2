//! sayzen's skills: the instruction encoder, the model cache, and (next) the
//! language-conditioned policies and their value functions.

pub mod encoder;
pub mod models;

#[cfg(test)]
mod tests;
