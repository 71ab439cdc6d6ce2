//! Datasets of demonstrations and the training loop of the policies.

use candle_core::backprop::GradStore;
use candle_core::{Device, Result, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::data::Episode;
use crate::features::{self, Frame, BINS, CHANNELS, PROPRIO};
use crate::policy::{self, Loss, Policy, PolicyConfig, Targets};

pub use crate::condition::skill_id;

/// Demonstration samples, compact, with their conditioning.
#[derive(Default)]
pub struct Dataset {
    /// Observations.
    pub frames: Vec<Frame>,
    /// Index into `texts` of each sample's instruction.
    pub text: Vec<usize>,
    /// The distinct instruction texts.
    pub texts: Vec<String>,
    /// Their embeddings (filled by the caller, same order as `texts`).
    pub embeddings: Vec<Vec<f32>>,
    /// Indices into `texts` of each sample's object words ([`crate::condition::object_words`]).
    pub words: Vec<Option<[usize; 2]>>,
    /// One-hot skill id of each sample.
    pub skill: Vec<usize>,
    /// Expert action bins.
    pub bins: Vec<[usize; 4]>,
    /// Expert suction.
    pub suction: Vec<bool>,
    /// The expert was done at this sample.
    pub terminate: Vec<bool>,
    /// Where the task's object is in the image (privileged; the auxiliary loss).
    pub target: Vec<Option<[f32; 2]>>,
}

impl Dataset {
    /// Samples of `episodes` whose camera image is `side`×`side`; episodes whose expert
    /// failed are left out.
    pub fn from_episodes(episodes: &[Episode], side: u32) -> Dataset {
        let mut d = Dataset::default();
        d.append(episodes, side);
        d
    }

    /// Adds the samples of `episodes` (as [`Dataset::from_episodes`]); texts not seen
    /// before go to the end of `texts`, whose embeddings the caller adds.
    pub fn append(&mut self, episodes: &[Episode], side: u32) {
        let d = self;
        let mut index: std::collections::HashMap<String, usize> = d
            .texts
            .iter()
            .enumerate()
            .map(|(i, t)| (t.clone(), i))
            .collect();
        for ep in episodes.iter().filter(|e| e.success) {
            for s in &ep.samples {
                let Ok(frame) = features::frame(&s.obs, (side, side)) else {
                    continue;
                };
                let mut at = |text: &str| {
                    *index.entry(text.to_string()).or_insert_with(|| {
                        d.texts.push(text.to_string());
                        d.texts.len() - 1
                    })
                };
                let t = at(&s.text);
                let words = crate::condition::object_words(&ep.task).map(|w| w.map(&mut at));
                d.frames.push(frame);
                d.text.push(t);
                d.words.push(words);
                d.skill.push(skill_id(&ep.task));
                d.bins.push(features::action_bins(&s.action));
                d.suction.push(s.action.suction);
                d.terminate.push(s.terminate);
                d.target.push(s.target);
            }
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Network inputs and targets of the samples `idx`.
    pub fn batch(&self, idx: &[usize], cfg: &PolicyConfig, dev: &Device) -> Result<Batch> {
        let b = idx.len();
        let side = self.frames[idx[0]].side;
        let mut image = Vec::with_capacity(b * CHANNELS * self.frames[idx[0]].pixels());
        let mut proprio = Vec::with_capacity(b * PROPRIO);
        let cond_dim = cfg.cond_dim;
        let mut cond = Vec::with_capacity(b * cond_dim);
        let mut bins = vec![0f32; b * 4 * BINS];
        let mut suction = Vec::with_capacity(b);
        let mut terminate = Vec::with_capacity(b);
        let mut target = Vec::with_capacity(2 * b);
        let mut mask = Vec::with_capacity(b);
        for (k, &i) in idx.iter().enumerate() {
            let t = self.target.get(i).copied().flatten();
            target.extend_from_slice(&t.unwrap_or([0.0, 0.0]));
            mask.push(t.is_some() as u8 as f32);
            let f = &self.frames[i];
            f.push_image(&mut image);
            proprio.extend_from_slice(&f.proprio);
            let words = self.words[i].map(|w| w.map(|t| self.embeddings[t].as_slice()));
            let sentence = &self.embeddings[self.text[i]];
            crate::condition::push_condition(cfg, self.skill[i], sentence, words, &mut cond);
            for (dim, &bin) in self.bins[i].iter().enumerate() {
                let at = (k * 4 + dim) * BINS;
                policy::smooth_label(bin, &mut bins[at..at + BINS]);
            }
            suction.push(self.suction[i] as u32);
            terminate.push(self.terminate[i] as u32);
        }
        let (h, w) = (side.1 as usize, side.0 as usize);
        Ok(Batch {
            image: Tensor::from_vec(image, (b, CHANNELS, h, w), dev)?,
            proprio: Tensor::from_vec(proprio, (b, PROPRIO), dev)?,
            cond: Tensor::from_vec(cond, (b, cond_dim), dev)?,
            targets: Targets {
                bins: Tensor::from_vec(bins, (b, 4, BINS), dev)?,
                suction: Tensor::from_vec(suction, b, dev)?,
                terminate: Tensor::from_vec(terminate, b, dev)?,
                target: Tensor::from_vec(target, (b, 2), dev)?,
                target_mask: Tensor::from_vec(mask, b, dev)?,
            },
        })
    }
}

/// Inputs and targets of one batch.
pub struct Batch {
    /// (B, 4, H, W).
    pub image: Tensor,
    /// (B, 7).
    pub proprio: Tensor,
    /// (B, cond_dim).
    pub cond: Tensor,
    /// What the expert did.
    pub targets: Targets,
}

/// Settings of a training run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainConfig {
    /// Optimiser steps.
    pub steps: usize,
    /// Samples per step.
    pub batch: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// AdamW weight decay.
    pub weight_decay: f64,
    /// Seed of the weights and of batch sampling.
    pub seed: u64,
    /// Each batch split into this many shards, each shard's forward and backward on a
    /// thread of its own, the step on the mean of their gradients (data parallelism
    /// across cores, as DDP does; each shard's loss is its own mean). 1: the whole batch
    /// in one pass.
    #[serde(default = "one_shard")]
    pub shards: usize,
}

fn one_shard() -> usize {
    1
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            steps: 3000,
            batch: 64,
            lr: 1e-3,
            weight_decay: 1e-4,
            seed: 0,
            shards: 1,
        }
    }
}

/// One logged point of a loss curve.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LossPoint {
    /// Optimiser step.
    pub step: usize,
    /// Total loss.
    pub total: f32,
    /// Action cross-entropy.
    pub action: f32,
    /// Suction cross-entropy.
    pub suction: f32,
    /// Terminate cross-entropy.
    pub terminate: f32,
    /// Auxiliary keypoint loss (squared image-position error of the task's object).
    pub keypoint: f32,
    /// Cross-entropy of the object map against a Gaussian at the object.
    pub map: f32,
    /// Squared image-position error of the finer keypoint on its crop (0 without it).
    pub refined: f32,
}

impl LossPoint {
    /// The mean of the shards' `points` of one step (empty: zeros).
    pub fn mean(points: &[LossPoint]) -> LossPoint {
        let n = points.len().max(1) as f32;
        let avg = |f: fn(&LossPoint) -> f32| points.iter().map(f).sum::<f32>() / n;
        LossPoint {
            step: points.first().map_or(0, |p| p.step),
            total: avg(|p| p.total),
            action: avg(|p| p.action),
            suction: avg(|p| p.suction),
            terminate: avg(|p| p.terminate),
            keypoint: avg(|p| p.keypoint),
            map: avg(|p| p.map),
            refined: avg(|p| p.refined),
        }
    }
}

/// The rate at `step`: cosine decay from `cfg.lr` to a tenth of it.
pub fn learning_rate(cfg: &TrainConfig, step: usize) -> f64 {
    let frac = step as f64 / cfg.steps.max(1) as f64;
    cfg.lr * (0.1 + 0.9 * 0.5 * (1.0 + (std::f64::consts::PI * frac).cos()))
}

/// Asks glibc to keep freed memory in the process instead of returning every large
/// buffer to the kernel. A training step allocates and frees tens of MB of activations;
/// by default each comes back as fresh zeroed pages, and page faults took half the step
/// (measured: 320 ms a step, 650 ms without). Process-wide and idempotent.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator thresholds; it is safe to call at any time.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
    }
}

/// Trains `policy` (whose parameters are `vars`) on `data`; calls `progress` after every
/// step. Returns the loss of every step.
pub fn train(
    policy: &Policy,
    vars: Vec<candle_core::Var>,
    data: &Dataset,
    cfg: &TrainConfig,
    progress: impl FnMut(&LossPoint),
) -> Result<Vec<LossPoint>> {
    let all = Mix {
        from: data.len(),
        share: 0.0,
    };
    train_mixed(policy, vars, data, cfg, all, progress)
}

/// How a batch is drawn: a share `share` of it from the samples at `from` and after
/// (a DAgger round's), the rest from those before.
#[derive(Clone, Copy, Debug)]
pub struct Mix {
    /// Where the samples drawn apart start.
    pub from: usize,
    /// Their share of each batch, in [0, 1].
    pub share: f64,
}

impl Mix {
    /// The sample indices `idx` (drawn alike over all `len`) mapped into the mix: the
    /// first `share × batch` of them onto the later samples, the rest onto the earlier.
    /// Deterministic, so a seed still gives the same batches.
    fn map(&self, idx: &[usize], len: usize) -> Vec<usize> {
        let (old, new) = (self.from.min(len), len - self.from.min(len));
        if new == 0 || old == 0 || self.share <= 0.0 {
            return idx.to_vec();
        }
        let k_new = (self.share.min(1.0) * idx.len() as f64).round() as usize;
        idx.iter()
            .enumerate()
            .map(|(k, &i)| if k < k_new { old + i % new } else { i % old })
            .collect()
    }
}

/// [`train`], with batches drawn as `mix` says.
pub fn train_mixed(
    policy: &Policy,
    vars: Vec<candle_core::Var>,
    data: &Dataset,
    cfg: &TrainConfig,
    mix: Mix,
    mut progress: impl FnMut(&LossPoint),
) -> Result<Vec<LossPoint>> {
    if data.is_empty() {
        return Err(crate::error::SkillsError::NoSamples.into());
    }
    let mut curve = Vec::with_capacity(cfg.steps);
    let loss = |step: usize, idx: &[usize]| batch_loss(policy, data, mix, step, idx);
    if cfg.shards > 1 {
        fit_sharded(vars, cfg, data.len(), 0x0ba7_c4e5, loss, |points| {
            let point = LossPoint::mean(&points);
            progress(&point);
            curve.push(point);
        })?;
        return Ok(curve);
    }
    fit(vars, cfg, data.len(), 0x0ba7_c4e5, |step, idx| {
        let (total, point) = loss(step, idx)?;
        progress(&point);
        curve.push(point);
        Ok(total)
    })?;
    Ok(curve)
}

/// The policy's loss on the samples `idx` (drawn as `mix` says) at step `step`, and its
/// logged point.
fn batch_loss(
    policy: &Policy,
    data: &Dataset,
    mix: Mix,
    step: usize,
    idx: &[usize],
) -> Result<(Tensor, LossPoint)> {
    let idx = mix.map(idx, data.len());
    let b = data.batch(&idx, policy.config(), &Device::Cpu)?;
    let (logits, keypoints) = policy.forward_with_keypoints(&b.image, &b.proprio, &b.cond)?;
    let Loss {
        total,
        action,
        suction,
        terminate,
        keypoint,
        map,
        refined,
    } = policy::loss_with_keypoints(&logits, Some(&keypoints), &b.targets)?;
    let point = LossPoint {
        step,
        total: total.to_scalar::<f32>()?,
        action,
        suction,
        terminate,
        keypoint,
        map,
        refined,
    };
    Ok((total, point))
}

/// [`fit`] with each batch in `cfg.shards` shards ([`TrainConfig::shards`]): each
/// shard's `loss` and its gradients on a thread of its own, then one AdamW step on their
/// mean. The batches are [`fit`]'s (the same seed draws the same indices). `logged`
/// gets each step's shard points.
pub fn fit_sharded<P: Send>(
    vars: Vec<candle_core::Var>,
    cfg: &TrainConfig,
    samples: usize,
    salt: u64,
    loss: impl Fn(usize, &[usize]) -> Result<(Tensor, P)> + Sync,
    mut logged: impl FnMut(Vec<P>),
) -> Result<()> {
    let loss = &loss;
    steps(vars.clone(), cfg, samples, salt, |opt, step, idx| {
        let size = idx.len().div_ceil(cfg.shards.max(1)).max(1);
        let shards: Vec<Result<(GradStore, P)>> = std::thread::scope(|s| {
            let handles: Vec<_> = idx
                .chunks(size)
                .map(|part| {
                    s.spawn(move || {
                        let (l, point) = loss(step, part)?;
                        Ok((l.backward()?, point))
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(crate::error::SkillsError::ShardPanicked.into()))
                })
                .collect()
        });
        let (grads, points): (Vec<GradStore>, Vec<P>) = shards
            .into_iter()
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .unzip();
        if let Some(mean) = mean_gradients(&vars, grads)? {
            opt.step(&mean)?;
        }
        logged(points);
        Ok(())
    })
}

/// The mean of the shards' gradients of every one of `vars`; `None` without shards.
fn mean_gradients(
    vars: &[candle_core::Var],
    mut grads: Vec<GradStore>,
) -> Result<Option<GradStore>> {
    let n = grads.len() as f64;
    let Some(mut mean) = grads.pop() else {
        return Ok(None);
    };
    for var in vars {
        let Some(mut g) = mean.remove(var.as_tensor()) else {
            continue;
        };
        for other in &grads {
            if let Some(o) = other.get(var.as_tensor()) {
                g = (g + o)?;
            }
        }
        mean.insert(var.as_tensor(), (g / n)?);
    }
    Ok(Some(mean))
}

/// The optimiser loop every network here shares: `cfg.steps` AdamW steps over `vars`,
/// each on a batch of `cfg.batch` sample indices below `samples` drawn from
/// `cfg.seed ^ salt`; `loss(step, indices)` returns the batch's loss to minimise.
pub fn fit(
    vars: Vec<candle_core::Var>,
    cfg: &TrainConfig,
    samples: usize,
    salt: u64,
    mut loss: impl FnMut(usize, &[usize]) -> Result<Tensor>,
) -> Result<()> {
    steps(vars, cfg, samples, salt, |opt, step, idx| {
        opt.backward_step(&loss(step, idx)?)
    })
}

/// What [`fit`] and [`fit_sharded`] share: the optimiser over `vars`, its learning rate
/// at each of `cfg.steps` steps, and each step's batch of sample indices drawn from
/// `cfg.seed ^ salt`, given to `step` to take the step.
fn steps(
    vars: Vec<candle_core::Var>,
    cfg: &TrainConfig,
    samples: usize,
    salt: u64,
    mut step: impl FnMut(&mut AdamW, usize, &[usize]) -> Result<()>,
) -> Result<()> {
    if samples == 0 {
        return Err(crate::error::SkillsError::NoSamples.into());
    }
    keep_freed_memory();
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: cfg.lr,
            weight_decay: cfg.weight_decay,
            ..Default::default()
        },
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ salt);
    for k in 0..cfg.steps {
        opt.set_learning_rate(learning_rate(cfg, k));
        let idx: Vec<usize> = (0..cfg.batch.min(samples))
            .map(|_| rng.gen_range(0..samples))
            .collect();
        step(&mut opt, k, &idx)?;
    }
    Ok(())
}

/// A fresh policy of `cfg` with weights drawn from `seed`, and its parameters.
pub fn fresh(cfg: &PolicyConfig, seed: u64) -> Result<(Policy, crate::params::Params)> {
    let mut p = crate::params::Params::seeded(seed);
    let policy = Policy::new(cfg, &mut p)?;
    Ok((policy, p))
}

#[cfg(test)]
mod tests {
    use super::Mix;

    #[test]
    fn a_mix_draws_its_share_from_the_later_samples_and_the_rest_from_the_earlier() {
        let idx: Vec<usize> = (0..64).map(|k| k * 37 % 110).collect();
        let mix = Mix {
            from: 100,
            share: 0.25,
        };
        let m = mix.map(&idx, 110);
        assert_eq!(m.len(), 64);
        assert!(m[..16].iter().all(|&i| (100..110).contains(&i)), "{m:?}");
        assert!(m[16..].iter().all(|&i| i < 100), "{m:?}");
        // No later samples, or no share: the draw as it was.
        assert_eq!(
            Mix {
                from: 110,
                share: 0.5
            }
            .map(&idx, 110),
            idx
        );
        assert_eq!(
            Mix {
                from: 100,
                share: 0.0
            }
            .map(&idx, 110),
            idx
        );
    }
}
