//! Calibrated refusal and asking for help: conformal prediction over each step's
//! candidates (KnowNo, Ren et al. 2023).
//!
//! At a step, each candidate's probability is the language model's (normalised over the
//! candidates) times the symbolic table's feasibility, normalised again over the
//! feasible ones ([`step_probs`]). On a calibration split of the generated corpus (never
//! an evaluation suite) every example is played with its gold steps as the history
//! (teacher forcing); its nonconformity is `1 − p` of the likeliest right step, at the
//! step where that is worst ([`example_score`]; a right step is any that leaves one
//! step fewer to the goals, [`crate::solve::right_steps`]). For a coverage of
//! `1 − ε`, `q̂` is the `⌈(n+1)(1−ε)⌉`-th smallest of the `n` scores ([`qhat`]); a step's
//! prediction set is every candidate of probability at least `1 − q̂` ([`set_of`]), and
//! on new examples drawn like the calibration ones every step's set holds a right step
//! with probability at least `1 − ε`.
//!
//! The planner asks when a step's set holds two or more actions that lead to different
//! ends, or "done" beside the first step it would take ([`crate::lookahead`]); "none of
//! these" refuses.
//! Pure: the model's scores come in through a closure.

use sayzen_schemas::vocab::Predicate;
use sayzen_schemas::ScoredCandidate;
use serde::{Deserialize, Serialize};

use crate::corpus::Example;
use crate::llm::CandidateLp;
use crate::select::{candidate_inputs, rule_out_moved, score_table, Normalise, DONE};
use crate::solve;
use crate::symbolic::Symbolic;

/// A calibration: what `q̂` is, for which model, and how it was found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The miscoverage asked for: sets hold a right step with probability `1 − ε`.
    pub epsilon: f64,
    /// The quantile of the calibration scores: a set keeps probabilities `≥ 1 − q̂`.
    pub qhat: f64,
    /// Calibration examples.
    pub examples: usize,
    /// sha256 of the adapter the scores came from ("none" for the base model).
    pub adapter_sha256: String,
    /// sha256 of the base model.
    pub base_sha256: String,
    /// How the model's scores were normalised (`trie`, `mean`, `sum`).
    pub normalise: String,
}

/// Why a calibration file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The file cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a calibration.
    #[error("{path}: not a calibration: {reason}")]
    Bad {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

impl Calibration {
    /// Reads a calibration written by [`Calibration::save`]; refuses a `q̂` or `ε`
    /// outside [0, 1].
    pub fn load(path: &std::path::Path) -> Result<Calibration, CalibrationError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Io {
            path: p.clone(),
            source,
        })?;
        let c: Calibration = serde_json::from_str(&text).map_err(|e| CalibrationError::Bad {
            path: p.clone(),
            reason: e.to_string(),
        })?;
        if !(0.0..=1.0).contains(&c.qhat) || !(0.0..1.0).contains(&c.epsilon) {
            return Err(CalibrationError::Bad {
                path: p,
                reason: format!("q̂ {} or ε {} is outside [0, 1]", c.qhat, c.epsilon),
            });
        }
        Ok(c)
    }

    /// Writes it as JSON.
    pub fn save(&self, path: &std::path::Path) -> Result<(), CalibrationError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| CalibrationError::Bad {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        std::fs::write(path, text + "\n").map_err(|source| CalibrationError::Io {
            path: path.display().to_string(),
            source,
        })
    }
}

/// `q̂` for miscoverage `epsilon` over calibration `scores`: the `⌈(n+1)(1−ε)⌉`-th
/// smallest, or 1 (every candidate in every set) when there are too few scores for
/// that rank.
pub fn qhat(scores: &[f64], epsilon: f64) -> f64 {
    let mut s: Vec<f64> = scores.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let k = ((n as f64 + 1.0) * (1.0 - epsilon)).ceil() as usize;
    if k == 0 || k > n {
        return 1.0;
    }
    s[k - 1]
}

/// The share of `scores` at or under `qhat`: the coverage on those examples.
pub fn coverage(scores: &[f64], qhat: f64) -> f64 {
    if scores.is_empty() {
        return 0.0;
    }
    scores.iter().filter(|&&s| s <= qhat).count() as f64 / scores.len() as f64
}

/// The prediction set of a step: the indices of the probabilities at least `1 − q̂`,
/// likeliest first.
pub fn set_of(probs: &[f64], qhat: f64) -> Vec<usize> {
    let floor = 1.0 - qhat;
    let mut set: Vec<usize> = (0..probs.len())
        .filter(|&i| probs[i] > 0.0 && probs[i] >= floor - 1e-12)
        .collect();
    set.sort_by(|&a, &b| probs[b].total_cmp(&probs[a]));
    set
}

/// A step's table as probabilities over what can be done: each candidate's score
/// (language model × affordance) over the sum of scores (all zero when none scores).
pub fn step_probs(table: &[ScoredCandidate]) -> Vec<f64> {
    let sum: f64 = table.iter().map(|c| c.score).sum();
    table
        .iter()
        .map(|c| if sum > 0.0 { c.score / sum } else { 0.0 })
        .collect()
}

/// One step's nonconformity: `1 −` the probability of the likeliest right candidate (1
/// when none is right).
pub fn step_score(probs: &[f64], right: &[bool]) -> f64 {
    let best = probs
        .iter()
        .zip(right)
        .filter(|(_, r)| **r)
        .map(|(p, _)| *p)
        .fold(0.0, f64::max);
    1.0 - best
}

/// One example's nonconformity, played with its gold plan as the history: the worst of
/// its steps' [`step_score`]s, the candidates being `candidates` (every skill text of
/// the table, "done" last) with the symbolic table's feasibility as the affordance.
/// `score(history, texts)` is the language model.
pub fn example_score<E>(
    ex: &Example,
    candidates: &[String],
    normalise: Normalise,
    mut score: impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, E>,
) -> Result<f64, E> {
    let goals: Vec<Predicate> = ex
        .success
        .iter()
        .filter_map(|p| Predicate::parse(p).ok())
        .collect();
    let mut table = Symbolic::new(&ex.objects);
    let mut worst: f64 = 0.0;
    for (k, gold) in ex.plan.iter().enumerate() {
        let history = &ex.plan[..k];
        let lps = score(history, candidates)?;
        let scored = feasible_table(&table, history, candidates, &lps, normalise);
        let right = solve::right_steps(&table, &goals, candidates);
        worst = worst.max(step_score(&step_probs(&scored), &right));
        if gold == DONE || table.apply(gold).is_err() {
            break;
        }
    }
    Ok(worst)
}

/// A step's score table with the symbolic table's feasibility (0 or 1) as the
/// affordance, and no block moved twice ([`rule_out_moved`]): the probabilities a set is made of.
pub fn feasible_table(
    table: &Symbolic,
    history: &[String],
    candidates: &[String],
    lps: &[CandidateLp],
    normalise: Normalise,
) -> Vec<sayzen_schemas::ScoredCandidate> {
    let feasible: Vec<f64> = candidates
        .iter()
        .map(|c| f64::from(u8::from(table.check(c).is_ok())))
        .collect();
    let mut inputs = candidate_inputs(candidates.to_vec(), lps, &feasible);
    rule_out_moved(&mut inputs, history);
    score_table(&inputs, normalise)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qhat_is_the_conformal_rank_and_covers_what_it_promises() {
        let scores: Vec<f64> = (1..=99).map(|i| f64::from(i) / 100.0).collect();
        // n = 99, ε = 0.1: rank ⌈100 · 0.9⌉ = 90.
        assert!((qhat(&scores, 0.1) - 0.90).abs() < 1e-12);
        assert!(coverage(&scores, qhat(&scores, 0.1)) >= 0.9);
        // Too few scores for the rank: every candidate is kept.
        assert_eq!(qhat(&[0.2, 0.3], 0.1), 1.0);
        assert_eq!(qhat(&[], 0.1), 1.0);
    }

    #[test]
    fn a_set_keeps_what_reaches_the_floor_likeliest_first() {
        let p = [0.1, 0.6, 0.0, 0.3];
        assert_eq!(set_of(&p, 0.75), [1, 3]);
        assert_eq!(set_of(&p, 0.95), [1, 3, 0]);
        // q̂ = 1 keeps every candidate that can be done, never an impossible one.
        assert_eq!(set_of(&p, 1.0), [1, 3, 0]);
        assert_eq!(step_score(&p, &[false, false, false, true]), 0.7);
        assert_eq!(step_score(&p, &[false; 4]), 1.0);
    }

    #[test]
    fn an_example_scores_its_worst_step() {
        let ex = Example {
            instruction: "put the red block in the green bowl".into(),
            objects: vec!["red block".into(), "blue block".into(), "green bowl".into()],
            plan: vec![
                "pick up the red block".into(),
                "place it in the green bowl".into(),
                DONE.into(),
            ],
            success: vec!["in(red block, green bowl)".into()],
            category: "seen",
            construction: "plain-put",
        };
        let texts: Vec<String> = [
            "pick up the red block",
            "pick up the blue block",
            "place it in the green bowl",
            DONE,
        ]
        .map(String::from)
        .to_vec();
        // The model: 0.8 on the gold step at the first two steps, 0.6 on "done" at the
        // last.
        let score = |h: &[String], t: &[String]| -> Result<Vec<CandidateLp>, ()> {
            let want = [0.8, 0.8, 0.6][h.len()];
            let gold = &ex.plan[h.len()];
            Ok(t.iter()
                .map(|c| {
                    let p: f64 = if c == gold { want } else { (1.0 - want) / 3.0 };
                    CandidateLp {
                        logprob: p.ln(),
                        tokens: 1,
                        worst_gap: 0.0,
                        constrained: p.ln(),
                    }
                })
                .collect())
        };
        let s = example_score(&ex, &texts, Normalise::Trie, score).unwrap();
        // The last step is the worst: "done" 0.6 beside the blue block's pick, 0.133
        // ("place" is infeasible with nothing held, the red block was moved once).
        assert!((s - (1.0 - 0.6 / (0.6 + 0.4 / 3.0))).abs() < 1e-9, "{s}");
    }
}
