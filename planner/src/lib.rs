//! The planner: SayCan selection over skill candidates scored by a language model and
//! the skills' affordances. So far the selection state machine ([`select`]); the
//! language model and the planner actor are the planner issue's next steps.

pub mod select;
