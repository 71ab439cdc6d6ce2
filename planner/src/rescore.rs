//! Re-scoring a recorded plan: each recorded step's table recomputed from its recorded
//! inputs (instruction, steps so far, candidate texts, affordances) with the same model,
//! and compared with what was recorded.

use std::collections::{BTreeMap, BTreeSet};

use sayzen_schemas::{PlanEvent, PlanEventKind, PlanStep, ScoredCandidate, ScoringInfo};
use serde::Serialize;

use crate::kernels::Kernel;
use crate::llm::{CandidateLp, LlmError};
use crate::select::{candidate_inputs, rule_out_done, score_table, Choose, Normalise};

/// Largest difference in a log-probability or score still counted as the same.
pub const TOLERANCE: f64 = 1e-6;

/// How one recomputed table compares with its recording.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StepCheck {
    /// Largest difference of a candidate's log-likelihood.
    pub max_logprob_diff: f64,
    /// Largest difference of a combined score.
    pub max_score_diff: f64,
    /// What differs beyond [`TOLERANCE`], if anything.
    pub mismatch: Option<String>,
}

/// The table of `step` recomputed: `score` gives the language model's log-likelihoods of
/// the recorded candidate texts; the recorded affordances are reused.
pub fn rescore_step(
    step: &PlanStep,
    done_ruled_out: bool,
    normalise: Normalise,
    score: impl FnOnce(&[String]) -> Result<Vec<CandidateLp>, LlmError>,
) -> Result<Vec<ScoredCandidate>, LlmError> {
    let texts: Vec<String> = step.candidates.iter().map(|c| c.text.clone()).collect();
    let afford: Vec<f64> = step.candidates.iter().map(|c| c.affordance).collect();
    let lp = score(&texts)?;
    let mut inputs = candidate_inputs(texts, &lp, &afford);
    if done_ruled_out {
        rule_out_done(&mut inputs);
    }
    Ok(score_table(&inputs, normalise))
}

/// Compares a recorded step with its recomputed table: same candidates, log-likelihoods
/// and scores within [`TOLERANCE`], and the recorded choice still the one `choose` makes
/// (or the one a user's answer pinned, `answered`, when it is a candidate that scores).
pub fn compare(
    step: &PlanStep,
    recomputed: &[ScoredCandidate],
    choose: Choose,
    answered: Option<&str>,
) -> StepCheck {
    let mut check = StepCheck::default();
    if step.candidates.len() != recomputed.len() {
        check.mismatch = Some(format!(
            "{} candidates recorded, {} recomputed",
            step.candidates.len(),
            recomputed.len()
        ));
        return check;
    }
    for (a, b) in step.candidates.iter().zip(recomputed) {
        let dl = (a.llm_logprob - b.llm_logprob).abs();
        let ds = (a.score - b.score).abs();
        check.max_logprob_diff = check.max_logprob_diff.max(dl);
        check.max_score_diff = check.max_score_diff.max(ds);
        if check.mismatch.is_none() && (dl > TOLERANCE || ds > TOLERANCE || a.text != b.text) {
            check.mismatch = Some(format!(
                "`{}`: recorded log-prob {:.6} score {:.6}, recomputed {:.6} / {:.6}",
                a.text, a.llm_logprob, a.score, b.llm_logprob, b.score
            ));
        }
    }
    let pinned = answered.filter(|a| {
        recomputed
            .iter()
            .any(|c| c.text == *a && c.affordance > 0.0)
    });
    let best = pinned.or_else(|| choose.pick(recomputed).map(|i| recomputed[i].text.as_str()));
    if check.mismatch.is_none() && best != Some(step.text.as_str()) {
        check.mismatch = Some(format!(
            "recorded choice `{}`, recomputed choice `{}`",
            step.text,
            best.unwrap_or("")
        ));
    }
    check
}

/// One re-scored plan.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PlanCheck {
    /// Plan id.
    pub plan_id: String,
    /// Steps re-scored.
    pub steps: usize,
    /// Largest log-likelihood difference.
    pub max_logprob_diff: f64,
    /// Largest score difference.
    pub max_score_diff: f64,
    /// The first difference, if any.
    pub mismatch: Option<String>,
}

/// Why a recording's plans cannot be scored again alike.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KernelError {
    /// A kernel this build does not know.
    #[error("the plans were scored with `{0}` products, which this build does not have")]
    Unknown(String),
    /// Plans scored with different products.
    #[error("the plans were scored with different products ({0}): verify them one file each")]
    Mixed(String),
}

/// The products the plans of `started` were scored with, to score them again alike:
/// f32, or the integer kernels (a vector path where this CPU has one, else the same
/// integers in plain Rust). Unknown or mixed products are an error, in words.
pub fn recorded_kernel(
    started: &BTreeMap<String, (String, ScoringInfo)>,
) -> Result<Kernel, KernelError> {
    let names: BTreeSet<&str> = (started.values())
        .map(|(_, s)| match s.kernel.as_str() {
            "" => "f32",
            k => k,
        })
        .collect();
    let names: Vec<&str> = names.into_iter().collect();
    match names.as_slice() {
        ["f32"] | [] => Ok(Kernel::F32),
        [one] => Kernel::from_name(one)
            .map(Kernel::same_integers)
            .ok_or_else(|| KernelError::Unknown(one.to_string())),
        _ => Err(KernelError::Mixed(names.join(", "))),
    }
}

/// How each recorded plan was scored (its `plan_started` event): instruction and
/// settings, by plan id.
pub fn started(events: &[PlanEvent]) -> BTreeMap<String, (String, ScoringInfo)> {
    events
        .iter()
        .filter_map(|e| match &e.kind {
            PlanEventKind::PlanStarted {
                instruction,
                scoring,
            } => Some((e.plan_id.clone(), (instruction.clone(), scoring.clone()))),
            _ => None,
        })
        .collect()
}

/// Why a recording's plans could not be scored again.
#[derive(Debug, thiserror::Error)]
pub enum RescoreError {
    /// A setting the recording names that this build does not know.
    #[error("plan {plan}: unknown {what} `{value}`")]
    Setting {
        /// The plan.
        plan: String,
        /// Which setting.
        what: &'static str,
        /// Its recorded value.
        value: String,
    },
    /// The language model failed.
    #[error(transparent)]
    Model(#[from] LlmError),
}

/// Every `step_chosen` table of the plans in `started` recomputed with `score`
/// (instruction, scene, history, candidate texts → log-likelihoods) and compared with its
/// recording; one check per plan, in plan-id order.
pub fn check_plans(
    events: &[PlanEvent],
    started: &BTreeMap<String, (String, ScoringInfo)>,
    mut score: impl FnMut(&str, &[String], &[String], &[String]) -> Result<Vec<CandidateLp>, LlmError>,
) -> Result<Vec<PlanCheck>, RescoreError> {
    let mut checks: BTreeMap<String, PlanCheck> = BTreeMap::new();
    // The users' answers by plan: the step each pins (its count of steps done before it).
    let mut asked: BTreeMap<&str, usize> = BTreeMap::new();
    let mut answers: BTreeMap<&str, Vec<(usize, &str)>> = BTreeMap::new();
    for e in events {
        match &e.kind {
            PlanEventKind::Question { step, .. } => {
                asked.insert(&e.plan_id, *step);
            }
            PlanEventKind::Answered { option: Some(text) } => {
                if let Some(k) = asked.remove(e.plan_id.as_str()) {
                    answers.entry(&e.plan_id).or_default().push((k, text));
                }
            }
            _ => {}
        }
        let PlanEventKind::StepChosen {
            step,
            history,
            scene,
            done_ruled_out,
        } = &e.kind
        else {
            continue;
        };
        let Some((instruction, scoring)) = started.get(&e.plan_id) else {
            continue;
        };
        let setting = |what, value: &str| RescoreError::Setting {
            plan: e.plan_id.clone(),
            what,
            value: value.to_string(),
        };
        let normalise = Normalise::parse(&scoring.normalise)
            .ok_or_else(|| setting("normalisation", &scoring.normalise))?;
        let choose = Choose::parse(&scoring.choose)
            .ok_or_else(|| setting("choice rule", &scoring.choose))?;
        let table = rescore_step(step, *done_ruled_out, normalise, |texts| {
            score(instruction, scene, history, texts)
        })?;
        let StepCheck {
            max_logprob_diff,
            max_score_diff,
            mismatch,
        } = compare(step, &table, choose, {
            let pins = answers.get(e.plan_id.as_str());
            pins.and_then(|p| p.iter().find(|(k, _)| *k == history.len()))
                .map(|(_, t)| *t)
        });
        let c = checks
            .entry(e.plan_id.clone())
            .or_insert_with(|| PlanCheck {
                plan_id: e.plan_id.clone(),
                ..Default::default()
            });
        c.steps += 1;
        c.max_logprob_diff = c.max_logprob_diff.max(max_logprob_diff);
        c.max_score_diff = c.max_score_diff.max(max_score_diff);
        if c.mismatch.is_none() {
            c.mismatch = mismatch.map(|m| format!("step {}: {m}", c.steps));
        }
    }
    Ok(checks.into_values().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lp(v: f64) -> CandidateLp {
        CandidateLp {
            logprob: v,
            tokens: 3,
            worst_gap: 0.0,
            constrained: v,
        }
    }

    #[test]
    fn a_recomputed_table_matches_its_recording_and_a_changed_one_does_not() {
        let scores = |t: &[String]| -> Result<Vec<CandidateLp>, LlmError> {
            Ok(t.iter().enumerate().map(|(i, _)| lp(-(i as f64))).collect())
        };
        let blank = PlanStep {
            text: "pick up the red block".into(),
            candidates: ["pick up the red block", "pick up the blue block", "done"]
                .iter()
                .map(|t| ScoredCandidate {
                    text: t.to_string(),
                    affordance: 0.9,
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        };
        let table = rescore_step(&blank, true, Normalise::Trie, scores).unwrap();
        assert_eq!(table[2].score, 0.0, "done ruled out");
        let recorded = PlanStep {
            candidates: table.clone(),
            ..blank.clone()
        };
        let again = rescore_step(&recorded, true, Normalise::Trie, scores).unwrap();
        let ok = compare(&recorded, &again, Choose::Best, None);
        assert_eq!(ok.mismatch, None);
        assert_eq!(ok.max_logprob_diff, 0.0);

        let mut tampered = recorded.clone();
        tampered.candidates[1].llm_logprob += 0.01;
        assert!(compare(&tampered, &again, Choose::Best, None)
            .mismatch
            .is_some());
        let wrong_choice = PlanStep {
            text: "pick up the blue block".into(),
            ..recorded
        };
        assert!(compare(&wrong_choice, &again, Choose::Best, None)
            .mismatch
            .unwrap()
            .contains("recorded choice"));
        // A user's answer pinned it: the recorded choice stands.
        let pinned = Some("pick up the blue block");
        assert!(compare(&wrong_choice, &again, Choose::Best, pinned)
            .mismatch
            .is_none());
    }
}
