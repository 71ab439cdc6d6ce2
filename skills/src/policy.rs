//! The skill policy network, by its old path: everything lives in [`crate::nets`].

pub use crate::nets::*;
