//! The refine stage: after the network has trained, its finer keypoint on a crop
//! ([`crate::nets::refine`]) trains alone, on the same demonstrations, by its own losses;
//! every other parameter stays as it trained. The head then reads a more exact position
//! of the object than the one it was trained on, which is what it does well with: given
//! the true position instead, the shipped pick picks 199 of 200 beside a same-colour
//! bowl, against 192 (docs/SKILLS.md, "Twenty-third session").

use candle_core::{Device, Tensor};

use super::{Progress, Result, TrainSpec};
use crate::nets::refine;
use crate::params::Params;
use crate::policy::{Policy, PolicyConfig};
use crate::train::{fit, fit_sharded, Dataset, TrainConfig};

/// Salt of the refine stage's fresh parameters and of its batches.
const SALT: u64 = 0x7e_f14e;

/// What the stage gives: the network's configuration and parameters with the finer
/// keypoint, and its squared position error every 10 steps (averaged over them).
pub struct Refined {
    pub cfg: PolicyConfig,
    pub params: Params,
    pub curve: Vec<f32>,
}

/// Trains the finer keypoint of the network `cfg` with trained `params` for
/// `spec.refine` steps on `data`; its parameters are drawn fresh where `params` has
/// none (from `spec.seed`), kept where it has.
pub fn run(
    spec: &TrainSpec,
    cfg: &PolicyConfig,
    params: &Params,
    data: &Dataset,
    progress: Progress,
) -> Result<Refined> {
    let cfg = cfg.clone().with_refine(true);
    let mut p = Params::warm(spec.seed ^ SALT, params);
    let net = Policy::new(&cfg, &mut p)?;
    let vars = p
        .named()
        .filter(|(n, _)| n.starts_with("refine."))
        .map(|(_, v)| v.clone())
        .collect();
    let tc = TrainConfig {
        steps: spec.refine,
        seed: spec.seed ^ SALT,
        ..spec.train.clone()
    };
    let dev = Device::Cpu;
    // A batch's loss and its squared position error (none: no object inside any
    // window of the batch, nothing to learn from it).
    let loss = |_step: usize, idx: &[usize]| -> candle_core::Result<(Tensor, Option<f32>)> {
        let b = data.batch(idx, &cfg, &dev)?;
        let (_, estimate) = net.forward_with_keypoints(&b.image, &b.proprio, &b.cond)?;
        let found = estimate
            .refined
            .as_ref()
            .ok_or(crate::error::SkillsError::NoRefine)?;
        match refine::losses(found, &b.targets.target, &b.targets.target_mask)? {
            Some((loss, err)) => Ok((loss, Some(err.to_scalar::<f32>()?))),
            None => Ok(((found.log_map.sum_all()? * 0.0)?, None)),
        }
    };
    let (mut curve, mut window, mut step) = (Vec::new(), Vec::new(), 0u64);
    let steps = spec.refine as u64;
    let mut log = |errs: &[Option<f32>]| {
        let errs: Vec<f32> = errs.iter().flatten().copied().collect();
        if !errs.is_empty() {
            window.push(errs.iter().sum::<f32>() / errs.len() as f32);
        }
        if window.len() == 10 {
            curve.push(window.iter().sum::<f32>() / 10.0);
            window.clear();
        }
        if step % 10 == 0 {
            progress("refine", step, steps);
        }
        step += 1;
    };
    if tc.shards > 1 {
        fit_sharded(vars, &tc, data.len(), SALT, loss, |errs| log(&errs))?;
    } else {
        fit(vars, &tc, data.len(), SALT, |step, idx| {
            let (l, err) = loss(step, idx)?;
            log(&[err]);
            Ok(l)
        })?;
    }
    progress("refine", steps, steps);
    Ok(Refined {
        cfg,
        params: p,
        curve,
    })
}
