//! What a network sees: an `Observation` turned into an image tensor's values and a
//! proprioception vector, the same way in training and on the bus.

use base64::Engine;
use sayzen_schemas::{Action, Observation};

/// Proprioception features: tool x, y, z (scaled to about ±1), sin and cos of yaw,
/// suction, holding.
pub const PROPRIO: usize = 7;

/// Image channels: red, green, blue, depth.
pub const CHANNELS: usize = 4;

/// Largest end-effector step the action bins cover (the sim's default clip): metres for
/// x, y, z, radians for yaw.
pub const MAX_STEP: [f64; 4] = [0.05, 0.05, 0.05, 0.4];

/// An observation, compact: 8-bit colour and depth in millimetres, as stored in a
/// dataset (20 KB at 64×64).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width and height.
    pub side: (u32, u32),
    /// RGB, row-major, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Depth in millimetres.
    pub depth_mm: Vec<u16>,
    /// [`PROPRIO`] values.
    pub proprio: [f32; PROPRIO],
}

/// Why an observation cannot be fed to a network.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FeatureError {
    /// The observation carries no camera image.
    #[error("the observation has no camera image")]
    NoCamera,
    /// The image is not what the network was trained on.
    #[error("camera image is {got:?}, the network takes {want:?}")]
    Size {
        /// Its size.
        got: (u32, u32),
        /// The size the network takes.
        want: (u32, u32),
    },
    /// The image bytes do not decode.
    #[error("camera image: {0}")]
    Bad(String),
}

/// The compact frame of `obs`, checked against the size the network takes.
pub fn frame(obs: &Observation, want: (u32, u32)) -> Result<Frame, FeatureError> {
    let cam = obs.camera.as_ref().ok_or(FeatureError::NoCamera)?;
    if (cam.width, cam.height) != want {
        return Err(FeatureError::Size {
            got: (cam.width, cam.height),
            want,
        });
    }
    let b64 = base64::engine::general_purpose::STANDARD;
    let rgb = b64
        .decode(&cam.rgb)
        .map_err(|e| FeatureError::Bad(format!("rgb: {e}")))?;
    let depth = b64
        .decode(&cam.depth)
        .map_err(|e| FeatureError::Bad(format!("depth: {e}")))?;
    let n = (cam.width * cam.height) as usize;
    if rgb.len() != 3 * n || depth.len() != 4 * n {
        return Err(FeatureError::Bad(format!(
            "{} rgb bytes and {} depth bytes for {n} pixels",
            rgb.len(),
            depth.len()
        )));
    }
    let depth_mm = depth
        .chunks_exact(4)
        .map(|c| {
            let d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            if d.is_finite() {
                (d * 1000.0).round().clamp(0.0, u16::MAX as f32) as u16
            } else {
                u16::MAX
            }
        })
        .collect();
    Ok(Frame {
        side: want,
        rgb,
        depth_mm,
        proprio: proprio(obs),
    })
}

/// The proprioception vector of `obs`.
pub fn proprio(obs: &Observation) -> [f32; PROPRIO] {
    let p = obs.ee_pose.position;
    [
        (p[0] / 0.25) as f32,
        ((p[1] + 0.0) / 0.25) as f32,
        ((p[2] - 0.15) / 0.15) as f32,
        obs.ee_yaw.sin() as f32,
        obs.ee_yaw.cos() as f32,
        if obs.gripper.suction { 1.0 } else { -1.0 },
        if obs.gripper.holding.is_some() {
            1.0
        } else {
            -1.0
        },
    ]
}

impl Frame {
    /// Pixels.
    pub fn pixels(&self) -> usize {
        (self.side.0 * self.side.1) as usize
    }

    /// The image as network input, channel-major (CHW): colour scaled to [-0.5, 0.5],
    /// depth to about ±1 around 1 m.
    pub fn push_image(&self, out: &mut Vec<f32>) {
        let n = self.pixels();
        for c in 0..3 {
            out.extend((0..n).map(|i| self.rgb[3 * i + c] as f32 / 255.0 - 0.5));
        }
        out.extend(
            self.depth_mm
                .iter()
                .map(|&d| ((d.min(2000) as f32 / 1000.0) - 1.0) * 2.0),
        );
    }
}

/// Number of bins each action dimension is cut into.
pub const BINS: usize = 256;

/// The bin of `v` in `[-max, max]`.
pub fn to_bin(v: f64, max: f64) -> usize {
    let v = if v.is_nan() { 0.0 } else { v };
    let u = ((v / max).clamp(-1.0, 1.0) + 1.0) / 2.0;
    ((u * BINS as f64) as usize).min(BINS - 1)
}

/// The centre value of bin `b` in `[-max, max]`.
pub fn from_bin(b: usize, max: f64) -> f64 {
    ((b as f64 + 0.5) / BINS as f64 * 2.0 - 1.0) * max
}

/// The action's four deltas as bins.
pub fn action_bins(a: &Action) -> [usize; 4] {
    [
        to_bin(a.dx, MAX_STEP[0]),
        to_bin(a.dy, MAX_STEP[1]),
        to_bin(a.dz, MAX_STEP[2]),
        to_bin(a.dyaw, MAX_STEP[3]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_round_trip_within_half_a_bin() {
        for &m in &MAX_STEP {
            for k in -20..=20 {
                let v = m * k as f64 / 20.0;
                let back = from_bin(to_bin(v, m), m);
                assert!((back - v).abs() <= m / BINS as f64 + 1e-12, "{v} -> {back}");
            }
            assert_eq!(to_bin(10.0 * m, m), BINS - 1);
            assert_eq!(to_bin(-10.0 * m, m), 0);
            assert_eq!(to_bin(f64::NAN, m), BINS / 2);
        }
    }
}
