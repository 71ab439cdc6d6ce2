//! The affordance: P(success | observation, skill text), SayCan's "can".
//!
//! A value network has the policy's trunk (CNN with FiLM on the instruction) and one
//! logit ([`Head::Value`]); it starts from the trained policy's weights. It learns from
//! situations of four kinds for a pick and four for a place, drawn per seed:
//!
//! - feasible: the skill's own episodes, from a randomly displaced arm; the label is
//!   whether the *learned policy*, rolled out from there, succeeded (so the value says
//!   what this skill will do, not what is possible in principle);
//! - a pick of a block that is not on the table, a pick while already holding another
//!   block, a pick of a block with another on top; a place with nothing held, a place
//!   on the held block itself, a place in or on something that is not on the table.
//!   The goal predicate cannot hold there, so these are labelled 0 without a rollout.
//!   Absent-object situations are measured but, by default, not learned from
//!   (`TrainSpec::value_absent`): the planner's candidates are the objects of
//!   `sim/state`, and an image cannot tell an absent bowl from one the arm hides. With
//!   training colours the absent object is never a held-out one (a purple block, an
//!   orange bowl): those words would otherwise reach the network only as
//!   "infeasible", and it learned to rate every purple-block pick near 0, pickable or
//!   not.
//!
//! Quality is measured on fresh seeds: ROC AUC between feasible and infeasible
//! situations, and calibration against the rollouts' outcomes.

use candle_core::{Device, Result, Tensor};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::vocab::CameraSettings;
use sayzen_schemas::{Action, Header, Observation, SceneSpec};
use sayzen_sim::experts::{Expert, Task};
use sayzen_sim::scene::COLORS;
use sayzen_sim::{SimConfig, World};
use serde::Serialize;

use crate::data::{self, Colours, Paraphraser, Skill};
use crate::features::{self, Frame, CHANNELS, PROPRIO};
use crate::policy::{self, Policy, PolicyConfig};
use crate::rollout::drive;
use crate::runner::{check_camera, training_camera, SkillPolicy};
use crate::train::TrainConfig;

/// What kind of situation a value sample comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Case {
    /// The skill's own task: the label is the learned policy's outcome.
    Feasible,
    /// The object named is not on the table.
    Absent,
    /// A pick while another block is held.
    Holding,
    /// A pick of a block with another on top.
    Covered,
    /// A place with nothing held.
    NothingHeld,
    /// A place on the block that is held.
    OnHeld,
}

impl Case {
    /// The goal can be reached from here.
    pub fn feasible(self) -> bool {
        self == Case::Feasible
    }
}

/// A world set up for one value sample.
pub struct Situation {
    /// The world, as the skill would find it.
    pub world: World,
    /// The task the text asks for.
    pub task: Task,
    /// The block the goal is about (the picked or the held one).
    pub block: String,
    /// The instruction.
    pub text: String,
    /// Its kind.
    pub case: Case,
}

/// The situation of `seed` for `skill`.
pub fn situation(
    seed: u64,
    skill: Skill,
    colours: Colours,
    phrases: &Paraphraser,
) -> Option<Situation> {
    let scene = data::scene(seed, colours);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7a1e_0f5e);
    let (x, own) = match colours {
        Colours::Crowded => data::crowd::task(&scene, skill, &mut rng),
        _ => data::task_of(&scene, skill, &mut rng),
    };
    let mut world = World::new(SimConfig::default(), &scene).ok()?;
    // A crowded situation: the earlier steps of a plan have left the target crowded
    // (the situation's other cases then happen in that world too).
    if colours == Colours::Crowded {
        data::crowd::arrange(&mut world, &x, &own, &mut rng)?;
    }
    let blocks: Vec<String> = sayzen_sim::scene::blocks(&scene)
        .into_iter()
        .cloned()
        .collect();
    let absent = |kind: &str, rng: &mut ChaCha8Rng| absent_object(&scene, kind, colours, rng);
    let pick = |world: &mut World, b: &str| {
        sayzen_sim::experts::run(world, &mut Expert::new(Task::Pick(b.to_string())));
        world.held() == Some(b)
    };
    let r: f64 = rng.gen();
    let (task, block, case) = match skill {
        Skill::Pick if r < 0.5 => (own, x, Case::Feasible),
        Skill::Pick if r < 2.0 / 3.0 => {
            let a = absent("block", &mut rng)?;
            (Task::Pick(a.clone()), a, Case::Absent)
        }
        Skill::Pick if r < 5.0 / 6.0 => {
            let other = blocks.iter().find(|b| **b != x)?.clone();
            if !pick(&mut world, &other) {
                return None;
            }
            (Task::Pick(x.clone()), x, Case::Holding)
        }
        Skill::Pick => {
            let top = blocks.iter().find(|b| **b != x)?.clone();
            if !pick(&mut world, &top) {
                return None;
            }
            sayzen_sim::experts::run(&mut world, &mut Expert::new(Task::PlaceOn(x.clone())));
            let on = sayzen_sim::predicates::Predicate::On(top, x.clone());
            if !on.holds(&world.state(Header::new("value"))) {
                return None;
            }
            (Task::Pick(x.clone()), x, Case::Covered)
        }
        Skill::Place if r < 0.5 => {
            if !pick(&mut world, &x) {
                return None;
            }
            (own, x, Case::Feasible)
        }
        Skill::Place if r < 0.65 => (own, x, Case::NothingHeld),
        Skill::Place if r < 0.9 => {
            if !pick(&mut world, &x) {
                return None;
            }
            (Task::PlaceOn(x.clone()), x, Case::OnHeld)
        }
        Skill::Place => {
            if !pick(&mut world, &x) {
                return None;
            }
            let task = if rng.gen_bool(0.5) {
                Task::PlaceIn(absent("bowl", &mut rng)?)
            } else {
                Task::PlaceOn(absent("block", &mut rng)?)
            };
            (task, x, Case::Absent)
        }
    };
    wander(&mut world, &mut rng);
    let text = phrases.draw(&task, &mut rng);
    Some(Situation {
        world,
        task,
        block,
        text,
        case,
    })
}

/// A `kind` ("block", "bowl") of a colour `scene` lacks, drawn from `rng`; of the
/// held-out colours only with `colours` held out.
fn absent_object(
    scene: &SceneSpec,
    kind: &str,
    colours: Colours,
    rng: &mut ChaCha8Rng,
) -> Option<String> {
    let mut cs: Vec<String> = COLORS
        .iter()
        .map(|c| format!("{} {kind}", c.0))
        .filter(|n| !scene.objects.contains(n))
        .filter(|n| colours == Colours::HeldOut || !data::held_out_role(n))
        .collect();
    cs.shuffle(rng);
    cs.into_iter().next()
}

/// Diversity: the arm a few random steps away from where the last motion left it (the
/// suction kept as it is).
fn wander(world: &mut World, rng: &mut ChaCha8Rng) {
    let suction = world.held().is_some();
    for _ in 0..rng.gen_range(0..6) {
        world.step(&Action {
            dx: rng.gen_range(-0.04..0.04),
            dy: rng.gen_range(-0.04..0.04),
            dz: rng.gen_range(0.0..0.03),
            suction,
            ..Default::default()
        });
    }
}

/// One labelled observation.
#[derive(Clone, Debug)]
pub struct ValueSample {
    /// What the network sees.
    pub frame: Frame,
    /// The instruction.
    pub text: String,
    /// What it asks for.
    pub task: Task,
    /// The situation's kind.
    pub case: Case,
    /// 1 if the skill succeeded from here.
    pub label: bool,
    /// The first observation of its situation (the one the planner asks about).
    pub first: bool,
}

/// The samples of situation `seed`: its first observation and, for a feasible one, up
/// to two more from the rollout (before a pick's grasp), all labelled with the
/// rollout's outcome.
pub fn samples(
    policy: &SkillPolicy,
    embed: &dyn Fn(&str) -> Result<Vec<f32>>,
    seed: u64,
    skill: Skill,
    colours: Colours,
    max_ticks: u32,
) -> Result<Vec<ValueSample>> {
    let phrases = Paraphraser::new();
    let Some(mut s) = situation(seed, skill, colours, &phrases) else {
        return Ok(Vec::new());
    };
    let side = policy.config().side as u32;
    let frame_of = |o: &Observation| features::frame(o, (side, side)).ok();
    let first = s.world.observe(Header::new("value"));
    let Some(first) = frame_of(&first) else {
        return Ok(Vec::new());
    };
    let mut later = Vec::new();
    let label = if s.case.feasible() {
        let cond = policy.condition(&s.task, &s.text, embed)?;
        let mut seen = Vec::new();
        drive(policy, &mut s.world, &cond, max_ticks, &mut |o| {
            if skill == Skill::Place || o.gripper.holding.is_none() {
                seen.push(o.clone());
            }
        })?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5a3b_1e00);
        for o in seen.choose_multiple(&mut rng, 2) {
            if let Some(f) = frame_of(o) {
                later.push(f);
            }
        }
        s.task
            .goal(&s.block)
            .holds(&s.world.state(Header::new("value")))
    } else {
        false
    };
    let mut out = vec![ValueSample {
        frame: first,
        text: s.text.clone(),
        task: s.task.clone(),
        case: s.case,
        label,
        first: true,
    }];
    out.extend(later.into_iter().map(|frame| ValueSample {
        frame,
        text: s.text.clone(),
        task: s.task.clone(),
        case: s.case,
        label,
        first: false,
    }));
    Ok(out)
}

/// A value network ready to score candidates.
pub struct ValueNet {
    net: Policy,
    camera: CameraSettings,
}

impl ValueNet {
    /// A value network from a network with a value head, trained on
    /// [`training_camera`]'s images.
    pub fn new(net: Policy) -> ValueNet {
        ValueNet {
            net,
            camera: training_camera(),
        }
    }

    /// Loads `<stem>.safetensors` with its `<stem>.json`.
    pub fn load(weights: &std::path::Path) -> Result<ValueNet> {
        let (p, _, camera) = SkillPolicy::load_file(weights)?;
        if p.config().head != policy::Head::Value {
            return Err(crate::error::SkillsError::WrongHead {
                path: weights.display().to_string(),
                want: "value network",
                why: "it has an action head",
            }
            .into());
        }
        Ok(ValueNet { net: p, camera })
    }

    /// [`check_camera`] for this network.
    pub fn check_camera(
        &self,
        sim: Option<&CameraSettings>,
    ) -> std::result::Result<(), crate::runner::CameraError> {
        check_camera(&self.camera, sim)
    }

    /// Its configuration.
    pub fn config(&self) -> &PolicyConfig {
        self.net.config()
    }

    /// P(success) for the frame under each conditioning vector, in one batch.
    pub fn values(&self, frame: &Frame, conds: &[Vec<f32>]) -> Result<Vec<f32>> {
        if conds.is_empty() {
            return Ok(Vec::new());
        }
        // In batches of at most 64, so that a long candidate list costs time, not memory.
        let mut out = Vec::with_capacity(conds.len());
        for chunk in conds.chunks(64) {
            let frames: Vec<&Frame> = vec![frame; chunk.len()];
            let b = batch(&frames, chunk, &Device::Cpu)?;
            out.extend(sigmoid(&self.net.forward(&b.0, &b.1, &b.2)?)?);
        }
        Ok(out)
    }

    /// The affordance of each candidate text for `skill` in the observation `obs`: the
    /// network's P(success), in one batch; 0 for a text that is not one of `skill`'s.
    pub fn affordances(
        &self,
        skill: Skill,
        encoder: &crate::encoder::Encoder,
        candidates: &[String],
        obs: &Observation,
    ) -> Result<Vec<f64>> {
        let mut conds = Vec::new();
        let mut slots = Vec::new();
        for c in candidates {
            match Task::parse(c) {
                Some(task) if Skill::of(&task) == skill => {
                    slots.push(Some(conds.len()));
                    let embed = |t: &str| Ok(encoder.embed(t)?);
                    conds.push(crate::runner::condition(self.config(), &task, c, embed)?);
                }
                _ => slots.push(None),
            }
        }
        let v = self.values_for(obs, &conds)?;
        Ok(slots
            .into_iter()
            .map(|s| s.map_or(0.0, |i| v[i] as f64))
            .collect())
    }

    /// P(success) for an observation, each candidate given by its conditioning.
    pub fn values_for(&self, obs: &Observation, conds: &[Vec<f32>]) -> Result<Vec<f32>> {
        let side = self.config().side as u32;
        let frame = features::frame(obs, (side, side)).map_err(candle_core::Error::wrap)?;
        self.values(&frame, conds)
    }
}

fn sigmoid(logits: &Tensor) -> Result<Vec<f32>> {
    Ok(logits
        .squeeze(1)?
        .to_vec1::<f32>()?
        .into_iter()
        .map(|z| 1.0 / (1.0 + (-z).exp()))
        .collect())
}

/// Image, proprioception and conditioning tensors of `frames` with `conds`.
fn batch(frames: &[&Frame], conds: &[Vec<f32>], dev: &Device) -> Result<(Tensor, Tensor, Tensor)> {
    let b = frames.len();
    let side = frames[0].side;
    let mut image = Vec::with_capacity(b * CHANNELS * frames[0].pixels());
    let mut proprio = Vec::with_capacity(b * PROPRIO);
    let mut cond = Vec::with_capacity(b * conds[0].len());
    for (f, c) in frames.iter().zip(conds) {
        f.push_image(&mut image);
        proprio.extend_from_slice(&f.proprio);
        cond.extend_from_slice(c);
    }
    Ok((
        Tensor::from_vec(image, (b, CHANNELS, side.1 as usize, side.0 as usize), dev)?,
        Tensor::from_vec(proprio, (b, PROPRIO), dev)?,
        Tensor::from_vec(cond, (b, conds[0].len()), dev)?,
    ))
}

/// Trains a value network on `data` (conditioning of sample `i` is `cond(i)`); returns
/// the loss of every step. With `cfg.shards` above 1 each batch is split across threads
/// ([`crate::train::fit_sharded`]), and a step's loss is its shards' mean.
pub fn train_value(
    net: &Policy,
    vars: Vec<candle_core::Var>,
    data: &[ValueSample],
    cond: &(dyn Fn(usize) -> Vec<f32> + Sync),
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(usize, f32),
) -> Result<Vec<f32>> {
    if data.is_empty() {
        return Err(crate::error::SkillsError::NoSamples.into());
    }
    let dev = Device::Cpu;
    let loss = |_step: usize, idx: &[usize]| -> Result<(Tensor, f32)> {
        let frames: Vec<&Frame> = idx.iter().map(|&i| &data[i].frame).collect();
        let conds: Vec<Vec<f32>> = idx.iter().map(|&i| cond(i)).collect();
        let labels: Vec<f32> = idx.iter().map(|&i| data[i].label as u8 as f32).collect();
        let (image, proprio, c) = batch(&frames, &conds, &dev)?;
        let labels = Tensor::from_vec(labels, idx.len(), &dev)?;
        let loss = policy::value_loss(&net.forward(&image, &proprio, &c)?, &labels)?;
        let l = loss.to_scalar::<f32>()?;
        Ok((loss, l))
    };
    let mut curve = Vec::with_capacity(cfg.steps);
    let mut log = |l: f32| {
        progress(curve.len(), l);
        curve.push(l);
    };
    if cfg.shards > 1 {
        crate::train::fit_sharded(vars, cfg, data.len(), 0x0a1f_fd0c, loss, |ls| {
            log(ls.iter().sum::<f32>() / ls.len().max(1) as f32)
        })?;
    } else {
        crate::train::fit(vars, cfg, data.len(), 0x0a1f_fd0c, |step, idx| {
            let (loss, l) = loss(step, idx)?;
            log(l);
            Ok(loss)
        })?;
    }
    Ok(curve)
}

/// Scores of a value network on held-out situations.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ValueQuality {
    /// Situations scored (their first observation).
    pub situations: usize,
    /// Of which feasible.
    pub feasible: usize,
    /// Rollout successes among the feasible.
    pub feasible_successes: usize,
    /// ROC AUC of the value between feasible and infeasible situations.
    pub auc_feasible: f64,
    /// The same without the situations that name an absent object: the situations the
    /// planner asks about (its candidates are the objects of `sim/state`).
    pub auc_feasible_present: f64,
    /// ROC AUC of the value against the rollouts' outcomes (success vs not).
    pub auc_outcome: f64,
    /// Mean value per case.
    pub mean_by_case: Vec<(Case, f64, usize)>,
    /// Calibration: (mean predicted, observed success rate, count) per tenth.
    pub calibration: Vec<(f64, f64, usize)>,
    /// Expected calibration error (count-weighted |predicted − observed|).
    pub ece: f64,
}

/// The ROC AUC of `scores` for positives `pos` (the Mann-Whitney U statistic, ties
/// counted half).
pub fn roc_auc(scores: &[f32], pos: &[bool]) -> f64 {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    idx.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    let (mut rank_sum, mut i) = (0.0, 0);
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && scores[idx[j + 1]] == scores[idx[i]] {
            j += 1;
        }
        let mid = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            if pos[k] {
                rank_sum += mid;
            }
        }
        i = j + 1;
    }
    let np = pos.iter().filter(|p| **p).count() as f64;
    let nn = pos.len() as f64 - np;
    if np == 0.0 || nn == 0.0 {
        return f64::NAN;
    }
    (rank_sum - np * (np + 1.0) / 2.0) / (np * nn)
}

/// Quality of predictions `p` on first-observation `samples`.
pub fn quality(samples: &[ValueSample], p: &[f32]) -> ValueQuality {
    let feasible: Vec<bool> = samples.iter().map(|s| s.case.feasible()).collect();
    let outcome: Vec<bool> = samples.iter().map(|s| s.label).collect();
    let mut by_case: Vec<(Case, f64, usize)> = Vec::new();
    for (s, &v) in samples.iter().zip(p) {
        match by_case.iter_mut().find(|c| c.0 == s.case) {
            Some(c) => {
                c.1 += v as f64;
                c.2 += 1;
            }
            None => by_case.push((s.case, v as f64, 1)),
        }
    }
    for c in &mut by_case {
        c.1 /= c.2 as f64;
    }
    let mut bins = vec![(0.0, 0.0, 0usize); 10];
    for (s, &v) in samples.iter().zip(p) {
        let b = ((v as f64 * 10.0) as usize).min(9);
        bins[b].0 += v as f64;
        bins[b].1 += s.label as u8 as f64;
        bins[b].2 += 1;
    }
    let n = samples.len().max(1) as f64;
    let mut ece = 0.0;
    for b in &mut bins {
        if b.2 > 0 {
            b.0 /= b.2 as f64;
            b.1 /= b.2 as f64;
            ece += b.2 as f64 / n * (b.0 - b.1).abs();
        }
    }
    ValueQuality {
        situations: samples.len(),
        feasible: feasible.iter().filter(|f| **f).count(),
        feasible_successes: samples
            .iter()
            .filter(|s| s.case.feasible() && s.label)
            .count(),
        auc_feasible: roc_auc(p, &feasible),
        auc_feasible_present: {
            let (ps, fs): (Vec<f32>, Vec<bool>) = samples
                .iter()
                .zip(p)
                .filter(|(s, _)| s.case != Case::Absent)
                .map(|(s, &v)| (v, s.case.feasible()))
                .unzip();
            roc_auc(&ps, &fs)
        },
        auc_outcome: roc_auc(p, &outcome),
        mean_by_case: by_case,
        calibration: bins,
        ece,
    }
}

#[cfg(test)]
mod tests;
