//! The one vocabulary every crate speaks: the objects of the table (colours, kinds,
//! sizes), the zones and success predicates, the skills with their language templates
//! and the tasks those templates make, the names actors go by, and the sim's settings as
//! they travel on `sim/episode`.
//!
//! It holds names and rules, no physics: `sim` builds its world from these objects,
//! `skills` trains on these tasks, `planner` fills these templates, and `actors` name
//! themselves with these words.

mod actors;
mod objects;
mod predicates;
mod settings;
mod tasks;

pub use actors::{goal_id, skill_actor, skill_of_actor, PLANNER, RECORDER, SIM};
pub use objects::{
    blocks, bowls, colour_of, kind_word, known_objects, parse_object, rgb, ObjectSpec, BLOCK_HALF,
    BOWL_BASE, BOWL_HEIGHT, BOWL_HOLDS, BOWL_RADIUS, BOWL_WALL, COLORS, MAX_OBJECTS, TOWER_MAX,
    WORK_HALF,
};
pub use predicates::{Predicate, Zone, ZONES, ZONE_EDGE};
pub use settings::{CameraSettings, Clock, SimSettings};
pub use tasks::{skill_spec, templates, Task, TaskKind, DONE, SKILLS, TASK_KINDS};

/// A word of the vocabulary that is not one.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum VocabError {
    /// An object name that is not `<colour> block` or `<colour> bowl`.
    #[error("bad object `{name}`: {reason}")]
    BadObject {
        /// The name given.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// A success predicate that does not parse.
    #[error("bad predicate `{text}`: {reason}")]
    BadPredicate {
        /// The text given.
        text: String,
        /// What is wrong.
        reason: String,
    },
}
