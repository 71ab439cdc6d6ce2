//! Look before moving: before the first step runs, the planner plays the whole plan the
//! language model has in mind forward on the symbolic table ([`Symbolic`]), and refuses
//! the instruction if that plan cannot be carried out by the skills.
//!
//! SayCan is greedy: "put the red block in the yellow bowl" with no yellow bowl on the
//! table has a perfectly good first step (pick up the red block) and only the second
//! goes wrong, after the robot has moved. The look-ahead chooses each step as the
//! closed loop would, with the symbolic table's feasibility (0 or 1) as the affordance,
//! and reads two signals of a plan the skills cannot express:
//! - the language model wanted to write something no candidate says: some token of the
//!   chosen step lies far below the model's own most likely token there (the instruction
//!   names a "purple block", the candidates only red and blue ones);
//! - the plan never reaches "done" within the step budget, or "done" comes first.
//!
//! No instruction is parsed: both signals come from the model's scores of the skills'
//! own texts.

use crate::llm::CandidateLp;
use crate::select::{best, candidate_inputs, score_table, Normalise, DONE};
use crate::symbolic::Symbolic;

/// Look-ahead settings.
#[derive(Clone, Debug, PartialEq)]
pub struct LookaheadConfig {
    /// Normalisation of the language model's scores (as the closed loop's).
    pub normalise: Normalise,
    /// Most steps to look ahead (not counting "done").
    pub max_steps: usize,
    /// A chosen step with a token this many nats below the model's own choice there
    /// refuses the plan.
    pub refuse_gap: f64,
}

impl Default for LookaheadConfig {
    fn default() -> Self {
        LookaheadConfig {
            normalise: Normalise::Trie,
            max_steps: 8,
            refuse_gap: 2.5,
        }
    }
}

/// One step of the look-ahead.
#[derive(Clone, Debug, PartialEq)]
pub struct AheadStep {
    /// The chosen text.
    pub text: String,
    /// Its language-model scores.
    pub lp: CandidateLp,
    /// Its normalised probability among the feasible candidates.
    pub prob: f64,
}

/// The plan played forward, and the verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct Lookahead {
    /// The steps chosen, "done" last when reached.
    pub steps: Vec<AheadStep>,
    /// Why the instruction is refused, or `None` to go ahead.
    pub refusal: Option<String>,
}

/// Plays the plan forward from `table`. `candidates` are every candidate text (the
/// state's); `score(history, texts)` is the language model's score of `texts` after the
/// steps so far.
pub fn look_ahead<E>(
    table: &Symbolic,
    candidates: &[String],
    cfg: &LookaheadConfig,
    mut score: impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, E>,
) -> Result<Lookahead, E> {
    let mut table = table.clone();
    let mut steps: Vec<AheadStep> = Vec::new();
    let mut history: Vec<String> = Vec::new();
    let refusal = loop {
        let lps = score(&history, candidates)?;
        let feasible: Vec<f64> = candidates
            .iter()
            .map(|c| f64::from(u8::from(table.check(c).is_ok())))
            .collect();
        let inputs = candidate_inputs(candidates.to_vec(), &lps, &feasible);
        let scored = score_table(&inputs, cfg.normalise);
        let Some(b) = best(&scored).filter(|&b| scored[b].score > 0.0) else {
            break Some("no step the skills can do is left".to_string());
        };
        let text = candidates[b].clone();
        steps.push(AheadStep {
            text: text.clone(),
            lp: lps[b],
            prob: scored[b].llm_prob,
        });
        if lps[b].worst_gap > cfg.refuse_gap {
            break Some(format!(
                "refused: the plan's step {} would be \"{}\", but the language model \
                 expected other words there ({:.1} nats below its own choice, over {:.1})",
                steps.len(),
                text,
                lps[b].worst_gap,
                cfg.refuse_gap
            ));
        }
        if text == DONE {
            break if history.is_empty() {
                Some("refused: the best first step is \"done\"".to_string())
            } else {
                None
            };
        }
        if history.len() >= cfg.max_steps {
            break Some(format!(
                "refused: the plan does not end within {} steps",
                cfg.max_steps
            ));
        }
        // A feasible step applies.
        let _ = table.apply(&text);
        history.push(text);
    };
    Ok(Lookahead { steps, refusal })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lp(logprob: f64, worst_gap: f64) -> CandidateLp {
        CandidateLp {
            logprob,
            tokens: 1,
            worst_gap,
            constrained: logprob,
        }
    }

    fn texts() -> Vec<String> {
        ["pick up the red block", "place it in the green bowl", DONE]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    fn table() -> Symbolic {
        Symbolic::new(&["red block".into(), "green bowl".into()])
    }

    /// A scorer that prefers, at step k, the k-th of `plan` with the given gap.
    fn scripted(
        plan: Vec<(&'static str, f64)>,
    ) -> impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, ()> {
        move |history, texts| {
            let (want, gap) = plan[history.len().min(plan.len() - 1)];
            Ok(texts
                .iter()
                .map(|t| {
                    if t == want {
                        lp(-0.1, gap)
                    } else {
                        lp(-5.0, 6.0)
                    }
                })
                .collect())
        }
    }

    #[test]
    fn a_plan_the_skills_can_do_goes_ahead() {
        let cfg = LookaheadConfig::default();
        let plan = vec![
            ("pick up the red block", 0.0),
            ("place it in the green bowl", 0.5),
            (DONE, 0.0),
        ];
        let la = look_ahead(&table(), &texts(), &cfg, scripted(plan)).unwrap();
        assert_eq!(la.refusal, None);
        let chosen: Vec<&str> = la.steps.iter().map(|s| s.text.as_str()).collect();
        assert_eq!(
            chosen,
            ["pick up the red block", "place it in the green bowl", DONE]
        );
    }

    #[test]
    fn a_step_the_model_did_not_want_refuses_before_anything_moves() {
        let cfg = LookaheadConfig::default();
        // The second step is the best there is, but far from what the model wanted.
        let plan = vec![
            ("pick up the red block", 0.0),
            ("place it in the green bowl", 7.0),
            (DONE, 0.0),
        ];
        let la = look_ahead(&table(), &texts(), &cfg, scripted(plan)).unwrap();
        assert!(la.refusal.as_deref().unwrap_or("").contains("step 2"));
    }

    #[test]
    fn done_first_refuses_and_infeasible_steps_are_never_chosen() {
        let cfg = LookaheadConfig::default();
        let la = look_ahead(&table(), &texts(), &cfg, scripted(vec![(DONE, 0.0)])).unwrap();
        assert!(la.refusal.is_some());
        // The model wants to place first; the table cannot, so it picks.
        let plan = vec![("place it in the green bowl", 0.0)];
        let la = look_ahead(&table(), &texts(), &cfg, scripted(plan)).unwrap();
        assert_eq!(la.steps[0].text, "pick up the red block");
    }

    #[test]
    fn a_plan_that_never_ends_is_refused() {
        let cfg = LookaheadConfig {
            max_steps: 3,
            ..Default::default()
        };
        // Pick and place forever.
        let mut k = 0;
        let score = |_: &[String], t: &[String]| -> Result<Vec<CandidateLp>, ()> {
            k += 1;
            Ok(t.iter()
                .map(|x| {
                    if x == DONE {
                        lp(-9.0, 0.0)
                    } else {
                        lp(-0.1, 0.0)
                    }
                })
                .collect())
        };
        let la = look_ahead(&table(), &texts(), &cfg, score).unwrap();
        assert!(la.refusal.unwrap().contains("within 3 steps"));
    }
}
