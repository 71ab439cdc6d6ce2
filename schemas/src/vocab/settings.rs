//! The sim's settings, as the sim runs with them and publishes them on `sim/episode`
//! (what `sayzen verify` re-simulates from).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// How the sim steps: control rate, physics substeps, step limits, camera.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq)]
pub struct SimSettings {
    /// Control ticks per second.
    pub control_hz: f64,
    /// Physics steps per control tick.
    pub substeps: u32,
    /// Largest end-effector step per tick: metres for x, y, z; radians for yaw.
    pub max_step: [f64; 4],
    /// Camera, or `None` for no images.
    pub camera: Option<CameraSettings>,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            control_hz: 10.0,
            substeps: 24,
            max_step: [0.05, 0.05, 0.05, 0.4],
            camera: Some(CameraSettings::default()),
        }
    }
}

impl SimSettings {
    /// The default settings with no camera (fast; for experts and tests).
    pub fn without_camera() -> Self {
        SimSettings {
            camera: None,
            ..SimSettings::default()
        }
    }
}

/// A pinhole camera looking at the table.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq)]
pub struct CameraSettings {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Vertical field of view in degrees.
    pub fov_y_deg: f64,
    /// Eye position in the world.
    pub eye: [f64; 3],
    /// Point the camera looks at.
    pub target: [f64; 3],
}

impl Default for CameraSettings {
    fn default() -> Self {
        CameraSettings {
            width: 64,
            height: 64,
            fov_y_deg: 42.0,
            eye: [0.0, 0.55, 0.62],
            target: [0.0, 0.06, 0.0],
        }
    }
}

/// What advances the sim's ticks.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum Clock {
    /// A tick advances when the skill driving the sim has answered the last observation
    /// (its `sim/cmd` names that tick); with no skill driving, time stands still. The
    /// results do not depend on machine load or network delay.
    Lockstep,
    /// A tick every `1 / (control_hz × speed)` seconds of wall time, applying the latest
    /// `sim/cmd` (real-time use, hardware in the loop).
    Wall {
        /// Multiple of real time.
        speed: f64,
    },
}

impl Clock {
    /// The clock's name in words (`lockstep`, `wall clock ×5`).
    pub fn describe(&self) -> String {
        match self {
            Clock::Lockstep => "lockstep".to_string(),
            Clock::Wall { speed } => format!("wall clock ×{speed}"),
        }
    }
}
