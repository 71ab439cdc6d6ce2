//! The stages of training, each returning data: demonstrations, closed-loop evaluation,
//! DAgger relabelling and value situations, spread over two threads with results that
//! do not depend on their timing.

use sayzen_sim::SimConfig;

use super::error::{Result, TrainError};
use super::{Progress, Success, TrainSpec};
use crate::data::{demonstrate, Colours, Paraphraser, Skill, Variation};
use crate::encoder::Encoder;
use crate::rollout::rollout;
use crate::runner::SkillPolicy;
use crate::value::{self, ValueSample};

/// `work` for every seed of `seeds` on two threads, the outputs joined in seed order (so
/// the result does not depend on the threads' timing), `progress` told under `stage`.
pub(super) fn on_two_threads<T: Send>(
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
            .map(|h| h.join().unwrap_or_else(|_| Err(TrainError::Worker)))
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
        let colours = scenes_of(spec, seed);
        // Repainted: a share of the scenes without a same-colour pair (which repainting
        // would take away).
        let repaint = colours == Colours::Training && repainted(spec, seed);
        Ok(demonstrate(
            &cfg,
            seed,
            spec.skill,
            colours,
            &phrases,
            spec.max_ticks,
            Variation { noise, repaint },
        )
        .into_iter()
        .collect())
    });
    // Demonstrating cannot fail (a failed episode is left out), so neither can this.
    episodes.unwrap_or_default()
}

/// The scenes of training episode `seed`: a same-coloured object beside the task's
/// ([`Colours::Distractor`]) for a share `spec.distractor_share` by seed, drawn apart
/// from the noisy ones; a crowded target ([`Colours::Crowded`]) for a share
/// `spec.crowded_share` of the rest, for places only; training colours otherwise.
/// (Crowded picks too, from a bowl or a stack, took the reduced recipe's pick from 77%
/// to 57% with training colours and did not raise its crowded picks: docs/SKILLS.md.)
fn scenes_of(spec: &TrainSpec, seed: u64) -> Colours {
    if (seed.wrapping_mul(0x2545_f491) % 1000) as f64 / 1000.0 < spec.distractor_share {
        Colours::Distractor
    } else if spec.skill == Skill::Place
        && (seed.wrapping_mul(0x6c8e_9cf5) % 1000) as f64 / 1000.0 < spec.crowded_share
    {
        Colours::Crowded
    } else {
        Colours::Training
    }
}

/// Whether the training scene of `seed` has its unnamed objects repainted.
fn repainted(spec: &TrainSpec, seed: u64) -> bool {
    (seed.wrapping_mul(0x4f1b_bcdd) % 1000) as f64 / 1000.0 < spec.repaint_share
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
        Colours::Distractor => "evaluation (same-colour distractors)",
        Colours::Crowded => "evaluation (crowded targets)",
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
/// threads (joined in seed order); the same share of them in same-colour distractor
/// scenes as the demonstrations.
pub(super) fn relabel(
    policy: &SkillPolicy,
    encoder: &Encoder,
    spec: &TrainSpec,
    skill: Skill,
    seeds: std::ops::Range<u64>,
    stage: &str,
    progress: Progress,
) -> Result<Vec<crate::data::Episode>> {
    let embed = |t: &str| Ok(encoder.embed(t)?);
    let seeds: Vec<u64> = seeds.collect();
    on_two_threads(&seeds, stage, progress, |seed| {
        let colours = scenes_of(spec, seed);
        let episodes =
            crate::rollout::relabelled(policy, &embed, seed, skill, colours, spec.max_ticks)?;
        Ok(episodes.into_iter().collect())
    })
}

/// Seeds of evaluation episodes start here, far from the demonstrations' seeds.
pub const EVAL_SEED: u64 = 1 << 40;

/// Value samples of the situations `seeds`, on two threads (the result does not depend
/// on their timing: each seed's samples are its own, joined in seed order).
pub(super) fn value_samples(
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
        Ok(value::samples(
            policy,
            &embed,
            seed,
            spec.skill,
            colours,
            spec.max_ticks,
        )?)
    })
}
