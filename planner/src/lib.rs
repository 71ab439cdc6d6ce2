//! The planner: SayCan over skill candidates scored by a language model and the skills'
//! affordances. The language model ([`llm`], [`model`]), what it reads and chooses from
//! ([`prompt`]), one step's selection ([`select`]), the look-ahead before the first step
//! ([`lookahead`] on the [`symbolic`] table), a whole plan's closed loop as a sans-io
//! state machine ([`plan_loop`]), the book of plans ([`book`]), evaluation suites
//! ([`suite`]), re-scoring recorded plans ([`rescore`]) and a generated plan corpus with
//! gold plans for teaching the model ([`corpus`]) and the adapter taught on it ([`tune`]). Pure: no network, no clock.

pub mod adapter;
pub mod book;
pub mod conformal;
pub mod corpus;
/// The integer products and elementwise code, a crate of their own (`kernels/`).
pub use sayzen_kernels as kernels;
pub mod llm;
pub mod lookahead;
pub mod model;
pub mod plan_loop;
pub mod prompt;
pub mod rescore;
pub mod select;
pub mod solve;
pub mod suite;
pub mod symbolic;
pub mod tune;
