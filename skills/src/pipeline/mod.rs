//! `sayzen train`, as a pure function: demonstrations, training, closed-loop evaluation
//! and the value network ([`stages`], [`value_stage`]) return data; [`artifacts`] is the
//! one place their files are written; [`TrainError`] says what went wrong.

pub mod artifacts;
mod error;
mod refine_stage;
pub mod stages;
mod value_stage;

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

pub use artifacts::{paths, value_paths};
pub use error::{Result, TrainError};
pub use stages::{demonstrations, evaluate, DAGGER_SEED, EVAL_SEED};
pub use value_stage::run_value;

use crate::data::{Colours, Skill};
use crate::encoder::Encoder;
use crate::params::Params;
use crate::policy::{PolicyConfig, Variant};
use crate::rollout::Rollout;
use crate::runner::SkillPolicy;
use crate::train::{fresh, train, train_mixed, Dataset, LossPoint, Mix, TrainConfig};
use crate::value::ValueQuality;

/// What to train.
#[derive(Clone, Debug, Serialize)]
pub struct TrainSpec {
    /// The skill.
    #[serde(skip)]
    pub skill: Skill,
    /// The conditioning variant.
    pub variant: Variant,
    /// Seed of everything: scenes, noise, weights, batches.
    pub seed: u64,
    /// Demonstration episodes.
    pub episodes: u64,
    /// Share of demonstrations run with perturbed actions.
    pub noisy_share: f64,
    /// The instructed object's colour and kind words join the instruction's embedding
    /// ([`PolicyConfig::words`], `film` only; on in the recipe: it took the held-out
    /// pick from 36% to 76% at the reduced recipe, docs/SKILLS.md).
    pub words: bool,
    /// A per-pixel colour detector asked for the colour word joins the object keypoint's
    /// map ([`PolicyConfig::colour_map`]; needs `words`; on in the recipe, docs/SKILLS.md
    /// "Twenty-first session").
    pub colour_map: bool,
    /// A detector on the depth image alone asked for the kind word joins it too
    /// ([`PolicyConfig::kind_map`]; needs `words`).
    pub kind_map: bool,
    /// The two maps alone locate a worded object ([`PolicyConfig::maps_alone`]).
    pub maps_alone: bool,
    /// The colour word reaches the colour map alone, not the trunk
    /// ([`PolicyConfig::colour_in_map_only`]; needs `colour_map`; on in the recipe: with
    /// the colour map alone the held-out place fell to 89.5% on 200 episodes, with this
    /// 98%, the held-out pick 94%; docs/SKILLS.md, runs 31 and 33).
    pub colour_in_map_only: bool,
    /// Steps of the refine stage after the training (0: none): a finer object keypoint
    /// on a crop of the full image trains alone and takes the trunk's keypoint's place
    /// in the head's input ([`PolicyConfig::refine`]; needs `colour_map`).
    pub refine: usize,
    /// Share of demonstrations in a scene with a same-coloured object beside the task's
    /// ([`Colours::Distractor`]); 0.3 took the pick beside a bowl of its colour from 84%
    /// to 93% (docs/SKILLS.md, runs 16 and 17).
    pub distractor_share: f64,
    /// Share of the other demonstrations whose objects the task does not name are
    /// painted, one in two, in colours no word names ([`crate::data::Variation`]).
    pub repaint_share: f64,
    /// Share of the demonstrations without a same-coloured pair whose target is crowded
    /// as earlier steps of a plan leave it ([`Colours::Crowded`]: a bowl already holding
    /// blocks, a block on another block, a pick from a bowl or a stack).
    pub crowded_share: f64,
    /// Size of those perturbations, as a share of the largest step.
    pub noise: f64,
    /// Optimiser settings.
    pub train: TrainConfig,
    /// Closed-loop evaluation episodes with training colours.
    pub eval_training: u64,
    /// Closed-loop evaluation episodes with held-out colours.
    pub eval_held_out: u64,
    /// Closed-loop evaluation episodes with a same-coloured object beside the task's.
    pub eval_distractor: u64,
    /// Closed-loop evaluation episodes with a crowded target.
    pub eval_crowded: u64,
    /// Tick budget of one skill run.
    pub max_ticks: u32,
    /// DAgger rounds after the first training: the policy drives, the expert labels.
    pub dagger_rounds: usize,
    /// Episodes the policy drives per DAgger round.
    pub dagger_episodes: u64,
    /// Optimiser steps after each DAgger round.
    pub dagger_steps: usize,
    /// Share of each batch after a DAgger round drawn from that round's relabelled
    /// samples (the rest from everything before); 0 draws from all samples alike, as
    /// run 9 did, whose relabelled states then outnumbered the demonstrations.
    pub dagger_share: f64,
    /// Learning rate of the training after each DAgger round (its own cosine decay).
    pub dagger_lr: f64,
    /// Policy weights to start from instead of fresh ones (the same variant); with
    /// `train.steps` 0 only the DAgger rounds train.
    pub init: Option<std::path::PathBuf>,
    /// Value-network (affordance) situations to learn from; 0 trains none. 2,400 in
    /// the recipe (the same 400 steps): with 1,200 the pick value rated feasible picks
    /// beside a bowl of the block's colour 0.87 on average and refused some that
    /// succeed; with 2,400, 0.95 (docs/SKILLS.md, "Twenty-second session").
    pub value_situations: u64,
    /// Value-network situations to measure on, per colour set.
    pub value_eval: u64,
    /// Whether the value network also learns from situations that name an object not
    /// on the table (off by default: the planner asks only about objects of
    /// `sim/state`, and an image cannot tell an absent bowl from one the arm hides;
    /// taught both, the place value rated a bowl behind the arm 0.01). They are still
    /// measured.
    pub value_absent: bool,
    /// Value-network optimiser settings.
    pub value_train: TrainConfig,
}

impl TrainSpec {
    /// The policy network this spec trains from fresh weights.
    pub fn network(&self) -> PolicyConfig {
        PolicyConfig::new(self.variant)
            .with_words(self.words)
            .with_colour_map(self.colour_map)
            .with_kind_map(self.kind_map)
            .with_maps_alone(self.maps_alone)
            .with_colour_in_map_only(self.colour_in_map_only)
    }

    /// `self` with what reads a missing input switched off: the colour map without the
    /// object's words, the colour word kept from the trunk without the colour map (it
    /// would reach the network nowhere). The recipe turns both on for film; `sayzen
    /// train` settles its spec after the flags, so `--words false` needs no other flag.
    pub fn settled(mut self) -> TrainSpec {
        self.colour_map &= self.words;
        self.colour_in_map_only &= self.colour_map;
        if !self.colour_map {
            self.refine = 0;
        }
        self
    }

    /// The default recipe for `skill` and `variant`.
    pub fn new(skill: Skill, variant: Variant, seed: u64) -> TrainSpec {
        TrainSpec {
            skill,
            variant,
            seed,
            episodes: 6000,
            noisy_share: 0.5,
            words: variant == Variant::Film,
            colour_map: variant == Variant::Film,
            kind_map: false,
            maps_alone: false,
            colour_in_map_only: variant == Variant::Film,
            refine: if variant == Variant::Film { 1000 } else { 0 },
            distractor_share: 0.3,
            repaint_share: 0.0,
            crowded_share: 0.0,
            noise: 0.3,
            train: TrainConfig {
                steps: 4000,
                seed,
                ..TrainConfig::default()
            },
            eval_training: 200,
            eval_held_out: 100,
            eval_distractor: 100,
            eval_crowded: 100,
            max_ticks: 60,
            dagger_rounds: 0,
            dagger_episodes: 600,
            dagger_steps: 600,
            dagger_share: 0.5,
            dagger_lr: 5e-4,
            init: None,
            value_situations: 2400,
            value_eval: 300,
            value_absent: false,
            value_train: TrainConfig {
                steps: 400,
                lr: 5e-4,
                seed: seed ^ 0x7a1e,
                ..TrainConfig::default()
            },
        }
    }
}

/// Closed-loop success of a set of episodes.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Success {
    /// Episodes run.
    pub episodes: u64,
    /// Successes.
    pub successes: u64,
    /// Share.
    pub rate: f64,
    /// Episodes that ended by the terminate head.
    pub terminated: u64,
    /// First few failures.
    pub failures: Vec<Rollout>,
}

/// What `sayzen train` writes as `<skill>-<variant>.report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Skill.
    pub skill: String,
    /// The skills whose demonstrations trained this network (it is shared by them).
    pub skills: Vec<String>,
    /// Recipe.
    pub spec: TrainSpec,
    /// Network.
    pub config: PolicyConfig,
    /// Parameters.
    pub parameters: usize,
    /// Demonstration samples.
    pub samples: usize,
    /// Distinct instruction phrasings seen in training.
    pub phrasings: usize,
    /// Seconds spent generating data, training and evaluating.
    pub seconds: [f64; 3],
    /// The loss every 10 steps (mean over those steps), DAgger rounds included.
    pub loss: Vec<LossPoint>,
    /// Samples added by each DAgger round.
    pub dagger_samples: Vec<usize>,
    /// The refine stage's squared position error of the finer keypoint every 10 steps
    /// (empty without the stage).
    pub refine_loss: Vec<f32>,
    /// Training colours.
    pub training: Success,
    /// Held-out colours (purple blocks, orange bowls).
    pub held_out: Success,
    /// Training colours, a same-coloured object beside the task's.
    pub distractor: Success,
    /// Training colours, a crowded target.
    pub crowded: Success,
    /// The value network, when one was trained.
    pub value: Option<ValueReport>,
}

/// What the value network's training wrote into the report.
#[derive(Clone, Debug, Serialize)]
pub struct ValueReport {
    /// Training samples (observations) and situations.
    pub samples: usize,
    /// Situations they came from.
    pub situations: usize,
    /// Positive labels among the samples.
    pub positives: usize,
    /// Seconds spent on rollouts, training and measuring.
    pub seconds: [f64; 3],
    /// Loss every 10 steps.
    pub loss: Vec<f32>,
    /// Fresh situations, training colours.
    pub training: ValueQuality,
    /// Fresh situations, held-out colours.
    pub held_out: ValueQuality,
    /// Fresh situations with a same-coloured object beside the task's (training colours).
    pub distractor: ValueQuality,
}

/// Progress: a stage name, done, total.
pub type Progress<'a> = &'a mut dyn FnMut(&str, u64, u64);

/// A network trained on the demonstrations of one or more skills.
struct Trained {
    policy: SkillPolicy,
    params: Params,
    cfg: PolicyConfig,
    curve: Vec<LossPoint>,
    dagger_samples: Vec<usize>,
    refine_loss: Vec<f32>,
    samples: usize,
    phrasings: usize,
    /// Seconds on data and on training.
    seconds: [f64; 2],
}

/// Trains the value networks of `skills` again from the policy already in `dir` (its
/// weights are not touched) and writes them with their calibration plots; the `value`
/// section of each skill's report is replaced. What `sayzen train --value-only` runs
/// when only the value recipe changed.
pub fn retrain_values(
    spec: &TrainSpec,
    skills: &[Skill],
    encoder: &Encoder,
    dir: &Path,
    progress: Progress,
) -> Result<Vec<ValueReport>> {
    let mut out = Vec::new();
    for &skill in skills {
        let spec = TrainSpec {
            skill,
            ..spec.clone()
        };
        let [weights, _, report_path, _] = paths(dir, skill, spec.variant);
        let (net, params) = SkillPolicy::load_with_params(&weights)?;
        let cfg = net.config();
        if cfg.head != crate::policy::Head::Action || cfg.variant != spec.variant {
            return Err(TrainError::NotPolicy {
                path: weights,
                variant: spec.variant.name().to_string(),
            });
        }
        let policy = SkillPolicy::new(net);
        let value = run_value(&spec, &policy, &params, encoder, dir, progress)?;
        artifacts::replace_report_value(&report_path, skill, &value)?;
        out.push(value);
    }
    Ok(out)
}

/// Runs the whole recipe for `spec.skill` alone and writes the weights, their config,
/// the report and the loss curve into `dir`.
pub fn run(spec: &TrainSpec, encoder: &Encoder, dir: &Path, progress: Progress) -> Result<Report> {
    let mut reports = run_joint(spec, &[spec.skill], encoder, dir, progress)?;
    Ok(reports.remove(0))
}

/// Runs the recipe of `spec` for one network shared by `skills` (`spec.skill` is
/// ignored): demonstrations of each (`spec.episodes` apiece), one training over all of
/// them, then per skill the closed-loop evaluation, the value network and the files in
/// `dir` (the same policy weights under each skill's name). One network for all skills
/// is what lets a colour learned in one skill's data (purple bowls for places) serve
/// another's (purple blocks for picks, held out).
pub fn run_joint(
    spec: &TrainSpec,
    skills: &[Skill],
    encoder: &Encoder,
    dir: &Path,
    progress: Progress,
) -> Result<Vec<Report>> {
    std::fs::create_dir_all(dir).map_err(error::io(dir))?;
    let trained = train_joint(spec, skills, encoder, progress)?;
    let mut reports = Vec::new();
    for &skill in skills {
        let spec = TrainSpec {
            skill,
            ..spec.clone()
        };
        reports.push(finish_skill(
            &spec, skills, &trained, encoder, dir, progress,
        )?);
    }
    Ok(reports)
}

/// Demonstrations of every skill, one training over all, then the DAgger rounds.
fn train_joint(
    spec: &TrainSpec,
    skills: &[Skill],
    encoder: &Encoder,
    progress: Progress,
) -> Result<Trained> {
    let t0 = Instant::now();
    let mut data = Dataset::from_episodes(&[], 64);
    for (part, &skill) in skills.iter().enumerate() {
        let one = TrainSpec {
            skill,
            ..spec.clone()
        };
        data.append(&demonstrations(&one, part as u64, progress), 64);
    }
    data.embeddings = data
        .texts
        .iter()
        .map(|t| encoder.embed(t))
        .collect::<std::result::Result<_, _>>()?;
    let t_data = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let (policy, params, cfg) = start(spec)?;
    let steps = spec.train.steps as u64;
    let mut curve = Vec::new();
    if steps > 0 {
        curve = train(&policy, params.vars(), &data, &spec.train, |p| {
            if p.step % 10 == 0 {
                progress("training", p.step as u64, steps);
            }
        })?;
        progress("training", steps, steps);
    }
    // The optimiser updates the network's variables in place, but the network that
    // trains keeps the keypoint sharpness it was built with (`Policy::new`): what drives
    // a DAgger round, and what is evaluated, measured by the values and saved, is the
    // network built again from the parameters trained so far, as its file loads.
    let mut dagger_samples = Vec::new();
    for round in 0..spec.dagger_rounds {
        let driver = SkillPolicy::from_params(&cfg, &params)?;
        let before = data.len();
        let job = Job {
            spec,
            skills,
            encoder,
        };
        let more = dagger_round(
            &job,
            round,
            (&driver, &policy, &params),
            &mut data,
            progress,
        )?;
        let offset = curve.len();
        curve.extend(more.into_iter().map(|mut p| {
            p.step += offset;
            p
        }));
        dagger_samples.push(data.len() - before);
    }
    let (cfg, params, refine_loss) = if spec.refine > 0 && cfg.colour_map {
        let r = refine_stage::run(spec, &cfg, &params, &data, progress)?;
        (r.cfg, r.params, r.curve)
    } else {
        (cfg, params, Vec::new())
    };
    let policy = SkillPolicy::from_params(&cfg, &params)?;
    Ok(Trained {
        policy,
        params,
        cfg,
        curve,
        dagger_samples,
        refine_loss,
        samples: data.len(),
        phrasings: data.texts.len(),
        seconds: [t_data, t1.elapsed().as_secs_f64()],
    })
}

/// The network training starts from: fresh weights of the spec's variant, or the
/// weights `spec.init` names (which must be of that variant).
fn start(spec: &TrainSpec) -> Result<(crate::policy::Policy, Params, PolicyConfig)> {
    let want = spec.network();
    let Some(path) = &spec.init else {
        let (policy, params) = fresh(&want, spec.seed)?;
        return Ok((policy, params, want));
    };
    let (policy, params) = SkillPolicy::load_with_params(path)?;
    let cfg = policy.config().clone();
    let shape = |c: &PolicyConfig| (c.variant, c.words, c.colour_map, c.kind_map, c.maps_alone);
    if shape(&cfg) != shape(&want) {
        return Err(TrainError::NotPolicy {
            path: path.clone(),
            variant: format!(
                "{} --words {} --colour-map {} --kind-map {} --maps-alone {}",
                spec.variant.name(),
                want.words,
                want.colour_map,
                want.kind_map,
                want.maps_alone
            ),
        });
    }
    Ok((policy, params, cfg))
}

/// What a joint training is asked to do.
struct Job<'a> {
    spec: &'a TrainSpec,
    skills: &'a [Skill],
    encoder: &'a Encoder,
}

/// One DAgger round: the policy drives, the expert labels, training goes on.
fn dagger_round(
    job: &Job,
    round: usize,
    (policy, trainee, params): (&SkillPolicy, &crate::policy::Policy, &Params),
    data: &mut Dataset,
    progress: Progress,
) -> Result<Vec<LossPoint>> {
    let Job {
        spec,
        skills,
        encoder,
    } = *job;
    let before = data.len();
    // Only the pick is relabelled: its expert can decide on the state alone
    // (`Expert::act_on_state`). The place's expert counts its release ticks and keeps
    // pushing down once its block rests a few millimetres off the spot, so on a
    // policy's states it labelled "hold still" where the policy had already released and
    // risen; one round of those labels took the place from 95% to 74% (docs/SKILLS.md).
    for (part, &skill) in skills.iter().enumerate() {
        if skill != Skill::Pick {
            continue;
        }
        let base =
            DAGGER_SEED + round as u64 * 1_000_000 + spec.seed * 10_000_000 + ((part as u64) << 32);
        let stage = format!("dagger {} rollouts", round + 1);
        let seeds = base..base + spec.dagger_episodes;
        let episodes = stages::relabel(policy, encoder, spec, skill, seeds, &stage, progress)?;
        data.append(&episodes, 64);
    }
    let known = data.embeddings.len();
    let new: Vec<Vec<f32>> = data.texts[known..]
        .iter()
        .map(|t| encoder.embed(t))
        .collect::<std::result::Result<_, _>>()?;
    data.embeddings.extend(new);
    let cfg = TrainConfig {
        steps: spec.dagger_steps,
        lr: spec.dagger_lr,
        seed: spec.train.seed ^ (round as u64 + 1),
        ..spec.train.clone()
    };
    let stage = format!("dagger {} training", round + 1);
    let mix = Mix {
        from: before,
        share: spec.dagger_share,
    };
    Ok(train_mixed(trainee, params.vars(), data, &cfg, mix, |p| {
        if p.step % 10 == 0 {
            progress(&stage, p.step as u64, cfg.steps as u64);
        }
    })?)
}

/// One skill of a joint training: its files, closed-loop evaluation and value network.
fn finish_skill(
    spec: &TrainSpec,
    skills: &[Skill],
    t: &Trained,
    encoder: &Encoder,
    dir: &Path,
    progress: Progress,
) -> Result<Report> {
    let [weights, config, report_path, png] = paths(dir, spec.skill, spec.variant);
    artifacts::write_network(&t.params, spec.skill, &t.cfg, &weights, &config)?;
    let t2 = Instant::now();
    let mut eval = |colours: Colours, episodes: u64| {
        let seeds = EVAL_SEED..EVAL_SEED + episodes;
        evaluate(
            &t.policy,
            encoder,
            spec.skill,
            colours,
            seeds,
            spec.max_ticks,
            progress,
        )
    };
    let training = eval(Colours::Training, spec.eval_training)?;
    let held_out = eval(Colours::HeldOut, spec.eval_held_out)?;
    let distractor = eval(Colours::Distractor, spec.eval_distractor)?;
    let crowded = eval(Colours::Crowded, spec.eval_crowded)?;
    let t_eval = t2.elapsed().as_secs_f64();
    let value = if spec.value_situations > 0 {
        Some(run_value(
            spec, &t.policy, &t.params, encoder, dir, progress,
        )?)
    } else {
        None
    };
    let report = Report {
        skill: spec.skill.name().to_string(),
        skills: skills.iter().map(|s| s.name().to_string()).collect(),
        spec: spec.clone(),
        config: t.cfg.clone(),
        parameters: t.params.count(),
        samples: t.samples,
        phrasings: t.phrasings,
        seconds: [t.seconds[0], t.seconds[1], t_eval],
        loss: artifacts::loss_curve(&t.curve),
        training,
        held_out,
        distractor,
        crowded,
        value,
        dagger_samples: t.dagger_samples.clone(),
        refine_loss: t.refine_loss.clone(),
    };
    artifacts::write_loss_png(&png, &report.loss)?;
    artifacts::write_json(&report_path, &report)?;
    Ok(report)
}
