//! The sayzen tabletop world: a rapier3d scene with a table, coloured blocks and bowls, a
//! UR5-like arm with a suction cup driven by end-effector deltas through inverse kinematics,
//! a ray-cast RGB-D camera, success predicates, and scripted experts.
//!
//! Pure: no network, no async, no clock, no unseeded randomness. The same episode spec and
//! the same actions give bit-identical states (rapier's `enhanced-determinism`).

pub mod arm;
pub mod camera;
pub mod convert;
mod driver;
pub mod experts;
pub mod predicates;
pub mod scene;
pub mod verify;
pub mod viz;
mod world;

pub use camera::{Camera, CameraConfig, Frame};
pub use driver::{Driver, StaleCmd};
pub use predicates::{Predicate, Zone};
pub use world::{wrap_angle, SimConfig, World, BASE_IN_WORLD, HOME, WORKSPACE};

/// What can go wrong building or resetting a world.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum SimError {
    /// An object name or a predicate that is not one of the vocabulary's.
    #[error(transparent)]
    Vocab(#[from] sayzen_schemas::vocab::VocabError),
    /// A scene that cannot be laid out.
    #[error("bad scene: {0}")]
    BadScene(String),
    /// A configuration that makes no sense.
    #[error("bad sim configuration: {0}")]
    BadConfig(String),
}
