//! The planner: SayCan selection over skill candidates scored by a language model and
//! the skills' affordances: the language model ([`llm`]) and the selection state
//! machine ([`select`]). The planner actor is the planner issue's next step.

pub mod llm;
pub mod lookahead;
pub mod model;
pub mod prompt;
pub mod rescore;
pub mod select;
pub mod suite;
pub mod symbolic;
