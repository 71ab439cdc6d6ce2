//! Training targets and losses: cross-entropy of the discretised action against a
//! Gaussian-smoothed target, the suction and terminate heads, the value head's binary
//! cross-entropy, and the object estimate's auxiliary losses.

use candle_core::{DType, Result, Tensor, D};

use super::layers::pixel_grid;
use super::policy::ObjectEstimate;
use crate::features::BINS;

/// Training targets of a batch.
pub struct Targets {
    /// Smoothed bin distributions (B, 4, BINS).
    pub bins: Tensor,
    /// Suction on (1) or off (0), (B,).
    pub suction: Tensor,
    /// Done (1) or not (0), (B,).
    pub terminate: Tensor,
    /// The task's object in the image, (B, 2) in [-1, 1].
    pub target: Tensor,
    /// 1 where `target` is known (B,).
    pub target_mask: Tensor,
}

pub use super::config::KEYPOINT_WEIGHT;

/// Smoothing of the bin targets, in bins.
pub const LABEL_SIGMA: f64 = 1.5;

/// A Gaussian bump around `bin`, normalised, written into `out` (BINS values).
pub fn smooth_label(bin: usize, out: &mut [f32]) {
    let mut sum = 0.0;
    for (j, o) in out.iter_mut().enumerate() {
        let d = j as f64 - bin as f64;
        let v = if d.abs() > 4.0 * LABEL_SIGMA {
            0.0
        } else {
            (-0.5 * (d / LABEL_SIGMA).powi(2)).exp()
        };
        *o = v as f32;
        sum += v;
    }
    for o in out.iter_mut() {
        *o /= sum as f32;
    }
}

/// The loss parts of a batch.
pub struct Loss {
    /// Sum of the parts, to minimise.
    pub total: Tensor,
    /// Cross-entropy of the four action dimensions (mean).
    pub action: f32,
    /// Cross-entropy of suction.
    pub suction: f32,
    /// Cross-entropy of terminate.
    pub terminate: f32,
    /// Mean squared image-position error of the keypoint (0 without keypoints).
    pub keypoint: f32,
    /// Cross-entropy of the object map against its target (0 without keypoints).
    pub map: f32,
    /// Mean squared image-position error of the finer keypoint on its crop, where the
    /// object is inside the crop (0 without it).
    pub refined: f32,
}

/// Binary cross-entropy of a value head's logits (B, 1) against labels (B,) in {0, 1}:
/// `softplus(z) − y·z`, written stably as `max(z, 0) + ln(1 + e^−|z|) − y·z`.
pub fn value_loss(logits: &Tensor, labels: &Tensor) -> Result<Tensor> {
    let z = logits.squeeze(1)?;
    let softplus = (z.relu()? + (z.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    (softplus - (labels * &z)?)?.mean_all()
}

/// Cross-entropy of the head's logits against `t`.
pub fn loss(logits: &Tensor, t: &Targets) -> Result<Loss> {
    loss_with_keypoints(logits, None, t)
}

/// Width of the Gaussian the object map is trained towards, in cells of the map.
pub const MAP_SIGMA: f64 = 1.0;

/// Normalised Gaussian bumps (B, side²) around `target` (B, 2) on a `side`×`side` map:
/// what the object map should look like.
pub fn target_maps(target: &Tensor, side: usize) -> Result<Tensor> {
    let grid = Tensor::from_vec(pixel_grid(side), (1, side * side, 2), target.device())?;
    let d2 = grid
        .broadcast_sub(&target.unsqueeze(1)?)?
        .sqr()?
        .sum(D::Minus1)?; // (B, N)
    let cell = 2.0 / side as f64;
    let logits = (d2 * (-0.5 / (MAP_SIGMA * cell).powi(2)))?;
    candle_nn::ops::softmax_last_dim(&logits)
}

/// [`loss`], plus the object estimate's losses where the object's position is known:
/// the cross-entropy of its map against a Gaussian around the true position
/// ([`MAP_SIGMA`]), and [`KEYPOINT_WEIGHT`] × the squared error of its expected
/// position. The map's cross-entropy is the dense signal (every cell is told whether it
/// is the object); the squared error alone lets the estimate settle between two blobs.
pub fn loss_with_keypoints(
    logits: &Tensor,
    estimate: Option<&ObjectEstimate>,
    t: &Targets,
) -> Result<Loss> {
    let b = logits.dim(0)?;
    let deltas = logits.narrow(1, 0, 4 * BINS)?.reshape((b, 4, BINS))?;
    let logp = candle_nn::ops::log_softmax(&deltas, D::Minus1)?;
    let action = (logp * &t.bins)?.sum(D::Minus1)?.mean_all()?.neg()?;
    let suction = candle_nn::loss::cross_entropy(&logits.narrow(1, 4 * BINS, 2)?, &t.suction)?;
    let terminate =
        candle_nn::loss::cross_entropy(&logits.narrow(1, 4 * BINS + 2, 2)?, &t.terminate)?;
    let mut total = ((&action * 4.0)? + &suction + (&terminate * 2.0)?)?;
    let scalar = |t: &Tensor| -> Result<f32> { t.to_dtype(DType::F32)?.to_scalar::<f32>() };
    let (mut keypoint, mut map, mut refined) = (0.0, 0.0, 0.0);
    if let Some(e) = estimate {
        let known = t.target_mask.sum_all()?.to_scalar::<f32>()?;
        if known > 0.0 {
            let err = (&e.position - &t.target)?.sqr()?.sum(D::Minus1)?; // (B,)
            let kp = ((err * &t.target_mask)?.sum_all()? / known as f64)?;
            let side = (e.log_map.dim(1)? as f64).sqrt().round() as usize;
            let want = target_maps(&t.target, side)?;
            let ce = (&want * &e.log_map)?.sum(D::Minus1)?.neg()?; // (B,)
            let ce = ((ce * &t.target_mask)?.sum_all()? / known as f64)?;
            keypoint = scalar(&kp)?;
            map = scalar(&ce)?;
            total = (total + (kp * KEYPOINT_WEIGHT)? + ce)?;
            if let Some(r) = &e.refined {
                if let Some((part, err)) = super::refine::losses(r, &t.target, &t.target_mask)? {
                    refined = scalar(&err)?;
                    total = (total + part)?;
                }
            }
            for (word_map, given) in &e.maps {
                // Each word map alone, where there is its word to look for.
                let mask = (&t.target_mask * given)?;
                let n = mask.sum_all()?.to_scalar::<f32>()?;
                if n > 0.0 {
                    let ce = (&want * word_map)?.sum(D::Minus1)?.neg()?;
                    total = (total + ((ce * mask)?.sum_all()? / n as f64)?)?;
                }
            }
        }
    }
    Ok(Loss {
        action: scalar(&action)?,
        suction: scalar(&suction)?,
        terminate: scalar(&terminate)?,
        keypoint,
        map,
        refined,
        total,
    })
}
