//! The value network (affordance) of a trained policy: rollouts of situations, training
//! warm-started from the policy's trunk, and its quality on fresh situations of both
//! colour sets and beside same-colour distractors.

use std::time::Instant;

use super::artifacts::{value_paths, write_calibration_png, write_network};
use super::error::Result;
use super::stages::{value_samples, EVAL_SEED};
use super::{Progress, TrainSpec, ValueReport};
use crate::data::Colours;
use crate::encoder::Encoder;
use crate::params::Params;
use crate::policy::Policy;
use crate::runner::condition;
use crate::runner::SkillPolicy;
use crate::value::{self, ValueNet, ValueQuality, ValueSample};

/// Trains and measures the value network of `spec` and writes it beside its policy in
/// `dir`.
pub fn run_value(
    spec: &TrainSpec,
    policy: &SkillPolicy,
    policy_params: &Params,
    encoder: &Encoder,
    dir: &std::path::Path,
    progress: Progress,
) -> Result<ValueReport> {
    let t0 = Instant::now();
    let base = spec.seed.wrapping_mul(7_000_003) ^ 0x7a1e_0000;
    let data = value_data(spec, policy, encoder, base, progress)?;
    let cfg = policy.config().value();
    let embed = |t: &str| Ok(encoder.embed(t)?);
    let conds: Vec<Vec<f32>> = data
        .iter()
        .map(|s| condition(&cfg, &s.task, &s.text, embed))
        .collect::<candle_core::Result<_>>()?;
    let t_data = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let mut params = Params::warm(spec.value_train.seed, policy_params);
    let net = Policy::new(&cfg, &mut params)?;
    let steps = spec.value_train.steps as u64;
    let curve = value::train_value(
        &net,
        params.vars(),
        &data,
        &|i| conds[i].clone(),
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
    write_network(&params, spec.skill, &cfg, &weights, &config)?;

    let t2 = Instant::now();
    // Measured as its file loads: built again from the trained parameters.
    let net = ValueNet::new(Policy::rebuilt(&cfg, &params)?);
    let mut measure = |colours: Colours, stage: &str| -> Result<ValueQuality> {
        let seeds = EVAL_SEED + 7_000..EVAL_SEED + 7_000 + spec.value_eval;
        let samples: Vec<ValueSample> =
            value_samples(policy, encoder, spec, colours, seeds, stage, progress)?
                .into_iter()
                .filter(|s| s.first)
                .collect();
        let mut p = Vec::with_capacity(samples.len());
        for s in &samples {
            let c = condition(net.config(), &s.task, &s.text, embed)?;
            p.push(net.values(&s.frame, &[c])?[0]);
        }
        Ok(value::quality(&samples, &p))
    };
    let training = measure(Colours::Training, "value measure (training colours)")?;
    let held_out = measure(Colours::HeldOut, "value measure (held-out colours)")?;
    // Where the planner met the value's false refusals: a feasible pick beside a bowl of
    // the block's colour.
    let distractor = measure(
        Colours::Distractor,
        "value measure (same-colour distractors)",
    )?;
    let t_eval = t2.elapsed().as_secs_f64();
    write_calibration_png(&png, &training, &held_out)?;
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
        distractor,
    })
}

/// The value's training samples: rollouts of `policy` from situations drawn from seed
/// `base` on, plain, beside a same-colour distractor and crowded, in `spec`'s shares.
fn value_data(
    spec: &TrainSpec,
    policy: &SkillPolicy,
    encoder: &Encoder,
    base: u64,
    progress: Progress,
) -> Result<Vec<ValueSample>> {
    // The same share of same-colour distractor scenes as the demonstrations: the planner
    // asks about picks beside a bowl of the block's colour too, and a value that never
    // saw one rated them as it rated the policies that failed there.
    let beside = (spec.value_situations as f64 * spec.distractor_share).round() as u64;
    // And of crowded targets: after a stack or a bowl that already holds blocks, a
    // value that never saw one stopped plans on their next step (docs/SKILLS.md).
    let crowded = ((spec.value_situations - beside) as f64 * spec.crowded_share).round() as u64;
    let plain = spec.value_situations - beside - crowded;
    let mut data = value_samples(
        policy,
        encoder,
        spec,
        Colours::Training,
        base..base + plain,
        "value rollouts",
        progress,
    )?;
    data.extend(value_samples(
        policy,
        encoder,
        spec,
        Colours::Distractor,
        base + plain..base + plain + beside,
        "value rollouts (same-colour distractors)",
        progress,
    )?);
    let first = base + plain + beside;
    if crowded > 0 {
        data.extend(value_samples(
            policy,
            encoder,
            spec,
            Colours::Crowded,
            first..first + crowded,
            "value rollouts (crowded targets)",
            progress,
        )?);
    }
    Ok(data
        .into_iter()
        .filter(|s| spec.value_absent || s.case != value::Case::Absent)
        .collect())
}
