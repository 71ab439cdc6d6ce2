//! `sayzen train`, as a pure function: demonstrations, training, closed-loop evaluation,
//! and the files a trained skill is made of.

use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Result;
use sayzen_sim::SimConfig;
use serde::Serialize;

use crate::data::{demonstrate, Colours, Paraphraser, Skill};
use crate::encoder::Encoder;
use crate::plot::{self, Series};
use crate::policy::{PolicyConfig, Variant};
use crate::runner::{rollout, PolicyFile, Rollout, SkillPolicy};
use crate::train::{fresh, train, Dataset, LossPoint, TrainConfig};
use crate::value::{self, ValueQuality, ValueSample};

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
    /// Size of those perturbations, as a share of the largest step.
    pub noise: f64,
    /// Optimiser settings.
    pub train: TrainConfig,
    /// Closed-loop evaluation episodes with training colours.
    pub eval_training: u64,
    /// Closed-loop evaluation episodes with held-out colours.
    pub eval_held_out: u64,
    /// Tick budget of one skill run.
    pub max_ticks: u32,
    /// DAgger rounds after the first training: the policy drives, the expert labels.
    pub dagger_rounds: usize,
    /// Episodes the policy drives per DAgger round.
    pub dagger_episodes: u64,
    /// Optimiser steps after each DAgger round.
    pub dagger_steps: usize,
    /// Value-network (affordance) situations to learn from; 0 trains none.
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
    /// The default recipe for `skill` and `variant`.
    pub fn new(skill: Skill, variant: Variant, seed: u64) -> TrainSpec {
        TrainSpec {
            skill,
            variant,
            seed,
            episodes: 6000,
            noisy_share: 0.5,
            noise: 0.3,
            train: TrainConfig {
                steps: 4000,
                seed,
                ..TrainConfig::default()
            },
            eval_training: 200,
            eval_held_out: 100,
            max_ticks: 60,
            dagger_rounds: 0,
            dagger_episodes: 600,
            dagger_steps: 600,
            value_situations: 1200,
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
    /// Training colours.
    pub training: Success,
    /// Held-out colours (purple blocks, orange bowls).
    pub held_out: Success,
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
}

/// Progress: a stage name, done, total.
pub type Progress<'a> = &'a mut dyn FnMut(&str, u64, u64);

/// `work` for every seed of `seeds` on two threads, the outputs joined in seed order (so
/// the result does not depend on the threads' timing), `progress` told under `stage`.
fn on_two_threads<T: Send>(
    seeds: &[u64],
    stage: &str,
    progress: Progress,
    work: impl Fn(u64) -> Result<Vec<T>> + Sync,
) -> Result<Vec<T>> {
    let total = seeds.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    let parts: Vec<Result<Vec<T>>> = std::thread::scope(|s| {
        let handles: Vec<_> = seeds
            .chunks(seeds.len().div_ceil(2).max(1))
            .map(|chunk| {
                let (done, work) = (&done, &work);
                s.spawn(move || -> Result<Vec<T>> {
                    let mut out = Vec::new();
                    for &seed in chunk {
                        out.extend(work(seed)?);
                        done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    Ok(out)
                })
            })
            .collect();
        loop {
            progress(
                stage,
                done.load(std::sync::atomic::Ordering::Relaxed),
                total,
            );
            if handles.iter().all(|h| h.is_finished()) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(200));
        }
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(candle_core::Error::Msg("a worker panicked".into())))
            })
            .collect()
    });
    let mut out = Vec::new();
    for p in parts {
        out.extend(p?);
    }
    Ok(out)
}

/// Generates demonstrations of `spec` (two threads; the result does not depend on
/// their timing). `part` tells the skills of one joint training apart: each draws its
/// scenes from its own seeds.
pub fn demonstrations(
    spec: &TrainSpec,
    part: u64,
    progress: Progress,
) -> Vec<crate::data::Episode> {
    let phrases = Paraphraser::new();
    let cfg = SimConfig::default();
    let seeds: Vec<u64> = (0..spec.episodes)
        .map(|e| {
            spec.seed
                .wrapping_mul(1_000_003)
                .wrapping_add(e)
                .wrapping_add(part << 32)
        })
        .collect();
    let noisy = |seed: u64| {
        // Which episodes are perturbed: a fixed share by seed.
        (seed.wrapping_mul(0x9e37_79b9) % 1000) as f64 / 1000.0 < spec.noisy_share
    };
    let episodes = on_two_threads(&seeds, "demonstrations", progress, |seed| {
        let noise = if noisy(seed) { spec.noise } else { 0.0 };
        Ok(demonstrate(
            &cfg,
            seed,
            spec.skill,
            Colours::Training,
            &phrases,
            spec.max_ticks,
            noise,
        )
        .into_iter()
        .collect())
    });
    // Demonstrating cannot fail (a failed episode is left out), so neither can this.
    episodes.unwrap_or_default()
}

/// Success of `policy` over closed-loop runs of the episodes `seeds`.
pub fn evaluate(
    policy: &SkillPolicy,
    encoder: &Encoder,
    skill: Skill,
    colours: Colours,
    seeds: std::ops::Range<u64>,
    max_ticks: u32,
    progress: Progress,
) -> Result<Success> {
    let episodes = seeds.end.saturating_sub(seeds.start);
    let first_seed = seeds.start;
    let mut s = Success::default();
    let mut embed = |t: &str| Ok(encoder.embed(t)?);
    let stage = match colours {
        Colours::Training => "evaluation (training colours)",
        Colours::HeldOut => "evaluation (held-out colours)",
    };
    for k in 0..episodes {
        progress(stage, k, episodes);
        let Some(r) = rollout(
            policy,
            &mut embed,
            first_seed + k,
            skill,
            colours,
            max_ticks,
        )?
        else {
            continue;
        };
        s.episodes += 1;
        s.terminated += r.terminated as u64;
        if r.success {
            s.successes += 1;
        } else if s.failures.len() < 8 {
            s.failures.push(r);
        }
    }
    progress(stage, episodes, episodes);
    s.rate = if s.episodes > 0 {
        s.successes as f64 / s.episodes as f64
    } else {
        0.0
    };
    Ok(s)
}

/// Seeds of DAgger episodes start here (between the demonstrations' and the evaluation's).
pub const DAGGER_SEED: u64 = 1 << 36;

/// DAgger episodes `seeds` of `skill` driven by `policy`, labelled by the expert, on two
/// threads (joined in seed order).
fn relabel(
    policy: &SkillPolicy,
    encoder: &Encoder,
    skill: Skill,
    seeds: std::ops::Range<u64>,
    max_ticks: u32,
    stage: &str,
    progress: Progress,
) -> Result<Vec<crate::data::Episode>> {
    let embed = |t: &str| Ok(encoder.embed(t)?);
    let seeds: Vec<u64> = seeds.collect();
    on_two_threads(&seeds, stage, progress, |seed| {
        Ok(
            crate::runner::relabelled(policy, &embed, seed, skill, max_ticks)?
                .into_iter()
                .collect(),
        )
    })
}

/// Seeds of evaluation episodes start here, far from the demonstrations' seeds.
pub const EVAL_SEED: u64 = 1 << 40;

/// Paths of a trained skill's files in `dir`.
pub fn paths(dir: &Path, skill: Skill, variant: Variant) -> [PathBuf; 4] {
    let stem = format!("{}-{}", skill.name(), variant.name());
    [
        dir.join(format!("{stem}.safetensors")),
        dir.join(format!("{stem}.json")),
        dir.join(format!("{stem}.report.json")),
        dir.join(format!("{stem}.loss.png")),
    ]
}

/// Paths of a skill's value network in `dir`: weights, config, calibration plot.
pub fn value_paths(dir: &Path, skill: Skill, variant: Variant) -> [PathBuf; 3] {
    let stem = format!("{}-{}-value", skill.name(), variant.name());
    [
        dir.join(format!("{stem}.safetensors")),
        dir.join(format!("{stem}.json")),
        dir.join(format!("{stem}.calibration.png")),
    ]
}

/// Value samples of the situations `seeds`, on two threads (the result does not depend
/// on their timing: each seed's samples are its own, joined in seed order).
fn value_samples(
    policy: &SkillPolicy,
    encoder: &Encoder,
    spec: &TrainSpec,
    colours: Colours,
    seeds: std::ops::Range<u64>,
    stage: &str,
    progress: Progress,
) -> Result<Vec<ValueSample>> {
    let embed = |t: &str| Ok(encoder.embed(t)?);
    let seeds: Vec<u64> = seeds.collect();
    on_two_threads(&seeds, stage, progress, |seed| {
        value::samples(policy, &embed, seed, spec.skill, colours, spec.max_ticks)
    })
}

/// Trains, measures and writes the value network of `spec` beside its trained policy.
fn run_value(
    spec: &TrainSpec,
    policy: &SkillPolicy,
    policy_params: &crate::params::Params,
    encoder: &Encoder,
    dir: &Path,
    progress: Progress,
) -> Result<ValueReport> {
    let msg = |e: std::io::Error| candle_core::Error::Msg(e.to_string());
    let t0 = Instant::now();
    let base = spec.seed.wrapping_mul(7_000_003) ^ 0x7a1e_0000;
    let data = value_samples(
        policy,
        encoder,
        spec,
        Colours::Training,
        base..base + spec.value_situations,
        "value rollouts",
        progress,
    )?
    .into_iter()
    .filter(|s| spec.value_absent || s.case != value::Case::Absent)
    .collect::<Vec<_>>();
    let texts: Vec<Vec<f32>> = data
        .iter()
        .map(|s| encoder.embed(&s.text))
        .collect::<std::result::Result<_, _>>()?;
    let t_data = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let cfg = PolicyConfig::value(spec.variant);
    let mut params = crate::params::Params::warm(spec.value_train.seed, policy_params);
    let net = crate::policy::Policy::new(&cfg, &mut params)?;
    let steps = spec.value_train.steps as u64;
    let curve = value::train_value(
        &net,
        params.vars(),
        &data,
        &|i| texts[i].clone(),
        &spec.value_train,
        &mut |step, _| {
            if step % 10 == 0 {
                progress("value training", step as u64, steps);
            }
        },
    )?;
    progress("value training", steps, steps);
    let t_train = t1.elapsed().as_secs_f64();
    let [weights, config, png] = value_paths(dir, spec.skill, spec.variant);
    params.save(&weights)?;
    let file = PolicyFile {
        skill: spec.skill.name().to_string(),
        config: cfg,
    };
    std::fs::write(
        &config,
        serde_json::to_string_pretty(&file).unwrap_or_default(),
    )
    .map_err(msg)?;

    let t2 = Instant::now();
    let net = value::ValueNet::new(net);
    let mut measure = |colours: Colours, stage: &str| -> Result<ValueQuality> {
        let seeds = EVAL_SEED + 7_000..EVAL_SEED + 7_000 + spec.value_eval;
        let samples: Vec<ValueSample> =
            value_samples(policy, encoder, spec, colours, seeds, stage, progress)?
                .into_iter()
                .filter(|s| s.first)
                .collect();
        let mut p = Vec::with_capacity(samples.len());
        for s in &samples {
            let c = encoder.embed(&s.text)?;
            p.push(net.values(&s.frame, &[c])?[0]);
        }
        Ok(value::quality(&samples, &p))
    };
    let training = measure(Colours::Training, "value measure (training colours)")?;
    let held_out = measure(Colours::HeldOut, "value measure (held-out colours)")?;
    let t_eval = t2.elapsed().as_secs_f64();
    let cal = |q: &ValueQuality| -> Vec<(f64, f64)> {
        q.calibration
            .iter()
            .filter(|b| b.2 > 0)
            .map(|b| (b.0, b.1))
            .collect()
    };
    plot::write_png(
        &png,
        &[
            Series {
                label: "perfect calibration",
                points: vec![(0.0, 0.0), (1.0, 1.0)],
                rgb: [170, 170, 170],
            },
            Series {
                label: "training colours",
                points: cal(&training),
                rgb: [200, 40, 40],
            },
            Series {
                label: "held-out colours",
                points: cal(&held_out),
                rgb: [40, 120, 200],
            },
        ],
        Some((0.0, 1.0)),
        false,
    )
    .map_err(msg)?;
    Ok(ValueReport {
        samples: data.len(),
        situations: data.iter().filter(|s| s.first).count(),
        positives: data.iter().filter(|s| s.label).count(),
        seconds: [t_data, t_train, t_eval],
        loss: curve
            .chunks(10)
            .map(|c| c.iter().sum::<f32>() / c.len() as f32)
            .collect(),
        training,
        held_out,
    })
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
    let msg = |e: String| candle_core::Error::Msg(e);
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
            return Err(msg(format!(
                "{} is not a {} policy",
                weights.display(),
                spec.variant.name()
            )));
        }
        let policy = SkillPolicy::new(net);
        let value = run_value(&spec, &policy, &params, encoder, dir, progress)?;
        // The report keeps its policy figures; only the value section is new.
        let mut report: serde_json::Value = std::fs::read_to_string(&report_path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_else(|| serde_json::json!({ "skill": skill.name() }));
        if let Some(obj) = report.as_object_mut() {
            obj.insert(
                "value".into(),
                serde_json::to_value(&value).map_err(|e| msg(e.to_string()))?,
            );
        }
        std::fs::write(
            &report_path,
            serde_json::to_string_pretty(&report).unwrap_or_default(),
        )
        .map_err(|e| msg(format!("{}: {e}", report_path.display())))?;
        out.push(value);
    }
    Ok(out)
}

/// Runs the whole recipe for `spec.skill` alone and writes the weights, their config,
/// the report and the loss curve into `dir`.
pub fn run(spec: &TrainSpec, encoder: &Encoder, dir: &Path, progress: Progress) -> Result<Report> {
    let mut reports = run_joint(spec, &[spec.skill], encoder, dir, progress)?;
    reports
        .pop()
        .ok_or_else(|| candle_core::Error::Msg("no report".into()))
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
    let msg = |e: std::io::Error| candle_core::Error::Msg(e.to_string());
    std::fs::create_dir_all(dir).map_err(msg)?;
    let per_skill = |skill: Skill| TrainSpec {
        skill,
        ..spec.clone()
    };
    let t0 = Instant::now();
    let mut data = Dataset::from_episodes(&[], 64);
    for (part, &skill) in skills.iter().enumerate() {
        let episodes = demonstrations(&per_skill(skill), part as u64, progress);
        data.append(&episodes, 64);
    }
    data.embeddings = data
        .texts
        .iter()
        .map(|t| encoder.embed(t))
        .collect::<std::result::Result<_, _>>()?;
    let t_data = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let cfg = PolicyConfig::new(spec.variant);
    let (policy, params) = fresh(&cfg, spec.seed)?;
    let steps = spec.train.steps as u64;
    let mut curve = train(&policy, params.vars(), &data, &spec.train, |p| {
        if p.step % 10 == 0 {
            progress("training", p.step as u64, steps);
        }
    })?;
    progress("training", steps, steps);
    let mut dagger_samples = Vec::new();
    // The optimiser updates the network's variables in place: the policy that drives
    // each DAgger round is the one trained so far.
    let skill_policy = SkillPolicy::new(policy);
    for round in 0..spec.dagger_rounds {
        let before = data.len();
        for (part, &skill) in skills.iter().enumerate() {
            let base = DAGGER_SEED
                + round as u64 * 1_000_000
                + spec.seed * 10_000_000
                + ((part as u64) << 32);
            let stage = format!("dagger {} rollouts", round + 1);
            let episodes = relabel(
                &skill_policy,
                encoder,
                skill,
                base..base + spec.dagger_episodes,
                spec.max_ticks,
                &stage,
                progress,
            )?;
            data.append(&episodes, 64);
        }
        dagger_samples.push(data.len() - before);
        let known = data.embeddings.len();
        for t in &data.texts[known..] {
            data.embeddings.push(encoder.embed(t)?);
        }
        let cfg = TrainConfig {
            steps: spec.dagger_steps,
            lr: spec.train.lr / 2.0,
            seed: spec.train.seed ^ (round as u64 + 1),
            ..spec.train.clone()
        };
        let stage = format!("dagger {} training", round + 1);
        let offset = curve.len();
        let more = train(skill_policy.network(), params.vars(), &data, &cfg, |p| {
            if p.step % 10 == 0 {
                progress(&stage, p.step as u64, cfg.steps as u64);
            }
        })?;
        curve.extend(more.into_iter().map(|mut p| {
            p.step += offset;
            p
        }));
    }
    let t_train = t1.elapsed().as_secs_f64();
    let mut reports = Vec::new();
    for &skill in skills {
        let spec = &per_skill(skill);
        let [weights, config, report_path, png] = paths(dir, spec.skill, spec.variant);
        params.save(&weights)?;
        let file = PolicyFile {
            skill: spec.skill.name().to_string(),
            config: cfg.clone(),
        };
        std::fs::write(
            &config,
            serde_json::to_string_pretty(&file).unwrap_or_default(),
        )
        .map_err(msg)?;

        let t2 = Instant::now();
        let training = evaluate(
            &skill_policy,
            encoder,
            spec.skill,
            Colours::Training,
            EVAL_SEED..EVAL_SEED + spec.eval_training,
            spec.max_ticks,
            progress,
        )?;
        let held_out = evaluate(
            &skill_policy,
            encoder,
            spec.skill,
            Colours::HeldOut,
            EVAL_SEED..EVAL_SEED + spec.eval_held_out,
            spec.max_ticks,
            progress,
        )?;
        let t_eval = t2.elapsed().as_secs_f64();
        let value = if spec.value_situations > 0 {
            Some(run_value(
                spec,
                &skill_policy,
                &params,
                encoder,
                dir,
                progress,
            )?)
        } else {
            None
        };
        let report = Report {
            skill: spec.skill.name().to_string(),
            skills: skills.iter().map(|s| s.name().to_string()).collect(),
            spec: spec.clone(),
            config: cfg.clone(),
            parameters: params.count(),
            samples: data.len(),
            phrasings: data.texts.len(),
            seconds: [t_data, t_train, t_eval],
            loss: loss_curve(&curve),
            training,
            held_out,
            value,
            dagger_samples: dagger_samples.clone(),
        };
        write_loss_png(&png, &report.loss)?;
        std::fs::write(
            &report_path,
            serde_json::to_string_pretty(&report).unwrap_or_default(),
        )
        .map_err(msg)?;
        reports.push(report);
    }
    Ok(reports)
}

/// The loss every 10 steps, averaged over them.
fn loss_curve(curve: &[LossPoint]) -> Vec<LossPoint> {
    curve
        .chunks(10)
        .map(|c| {
            let n = c.len() as f32;
            LossPoint {
                step: c[0].step,
                total: c.iter().map(|p| p.total).sum::<f32>() / n,
                action: c.iter().map(|p| p.action).sum::<f32>() / n,
                suction: c.iter().map(|p| p.suction).sum::<f32>() / n,
                terminate: c.iter().map(|p| p.terminate).sum::<f32>() / n,
                keypoint: c.iter().map(|p| p.keypoint).sum::<f32>() / n,
                map: c.iter().map(|p| p.map).sum::<f32>() / n,
            }
        })
        .collect()
}

/// Writes the loss curve as a PNG.
fn write_loss_png(png: &Path, loss: &[LossPoint]) -> Result<()> {
    let msg = |e: std::io::Error| candle_core::Error::Msg(e.to_string());
    let pts = |f: fn(&LossPoint) -> f32| -> Vec<(f64, f64)> {
        loss.iter().map(|p| (p.step as f64, f(p) as f64)).collect()
    };
    plot::write_png(
        png,
        &[
            Series {
                label: "total",
                points: pts(|p| p.total),
                rgb: [20, 20, 20],
            },
            Series {
                label: "action",
                points: pts(|p| p.action),
                rgb: [200, 40, 40],
            },
            Series {
                label: "suction",
                points: pts(|p| p.suction),
                rgb: [40, 120, 200],
            },
            Series {
                label: "terminate",
                points: pts(|p| p.terminate),
                rgb: [40, 160, 60],
            },
            Series {
                label: "keypoint",
                points: pts(|p| p.keypoint),
                rgb: [160, 60, 200],
            },
            Series {
                label: "object map",
                points: pts(|p| p.map),
                rgb: [220, 140, 20],
            },
        ],
        None,
        false,
    )
    .map_err(msg)?;

    Ok(())
}
