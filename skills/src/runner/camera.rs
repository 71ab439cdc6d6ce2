//! The camera a network learned from, and the check that a sim renders through the same
//! one.

use sayzen_schemas::vocab::CameraSettings;
use sayzen_sim::SimConfig;

/// The sim's camera until the sixteenth session (55°, the work area in about half the
/// image): what every policy file without a `camera` was trained with.
pub fn camera_before_zoom() -> CameraSettings {
    CameraSettings {
        fov_y_deg: 55.0,
        target: [0.0, -0.04, 0.0],
        ..CameraSettings::default()
    }
}

/// Refuses a sim whose camera is not `trained`, the one a network learned from: the
/// same image size with another field of view or pose would be read without error and
/// steer the arm wrong.
pub fn check_camera(
    trained: &CameraSettings,
    sim: Option<&CameraSettings>,
) -> std::result::Result<(), CameraError> {
    let Some(sim) = sim else {
        return Err(CameraError::NoCamera);
    };
    if sim == trained {
        return Ok(());
    }
    let say = |c: &CameraSettings| {
        format!(
            "{}×{} px, {}° field of view, eye {:?} looking at {:?}",
            c.width, c.height, c.fov_y_deg, c.eye, c.target
        )
    };
    Err(CameraError::Other {
        trained: say(trained),
        sim: say(sim),
    })
}

/// Why a network cannot be used with a sim's camera.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CameraError {
    /// The sim renders nothing.
    #[error("the sim has no camera, and the network sees through one")]
    NoCamera,
    /// Another camera than the network learned from (both in words).
    #[error("it was trained on a camera of {trained}, and the sim renders {sim}")]
    Other {
        /// The camera it learned from.
        trained: String,
        /// The sim's.
        sim: String,
    },
}

/// The camera the demonstrations and evaluations render with.
pub fn training_camera() -> CameraSettings {
    SimConfig::default()
        .camera
        .unwrap_or_else(CameraSettings::default)
}
