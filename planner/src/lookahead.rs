//! Look before moving: before the first step runs, the planner plays the whole plan the
//! language model has in mind forward on the symbolic table ([`Symbolic`]), and refuses
//! the instruction if that plan cannot be carried out by the skills.
//!
//! SayCan is greedy: "put the red block in the yellow bowl" with no yellow bowl on the
//! table has a perfectly good first step (pick up the red block) and only the second
//! goes wrong, after the robot has moved. The look-ahead chooses each step as the
//! closed loop would, with the symbolic table's feasibility (0 or 1) as the affordance,
//! and reads two signals of a plan the skills cannot express:
//! - the language model wants an object the table lacks: each chosen step is scored a
//!   second time among the same templates filled with every object the robot knows of
//!   (the sim's colours), and more than [`LookaheadConfig::refuse_absent`] of the
//!   probability of the step's template goes to absent ones (the instruction names a
//!   "purple block", the table has red and blue ones);
//! - the plan never reaches "done" within the step budget, or "done" comes first.
//!
//! With a calibration ([`LookaheadConfig::qhat`], [`crate::conformal`]) each step also
//! has a prediction set: the candidates the model finds likely enough to cover a right
//! step at the calibrated rate. The planner asks ([`Question`]) when a step's set holds
//! two or more actions that, each played forward, end in different tables, and when the
//! first step's set holds "done" beside the action the model would take (is anything
//! meant at all?); "none of these" refuses. The answers given so far are the steps they
//! chose ([`Answer`]).
//!
//! No instruction is parsed: every signal comes from the model's scores of the skills'
//! own texts.

use sayzen_schemas::{SkillSpec, WorldState};

use crate::conformal;
use crate::llm::CandidateLp;
use crate::prompt::{candidates, Candidate};
use crate::select::{candidate_inputs, rule_out_moved, score_table, Choose, Normalise, DONE};
use crate::symbolic::Symbolic;
use sayzen_schemas::vocab::Task;

/// Look-ahead settings.
#[derive(Clone, Debug, PartialEq)]
pub struct LookaheadConfig {
    /// Normalisation of the language model's scores (as the closed loop's).
    pub normalise: Normalise,
    /// How each step is chosen (as the closed loop's).
    pub choose: Choose,
    /// Most steps to look ahead (not counting "done").
    pub max_steps: usize,
    /// A chosen step refuses the plan when more than this share of the model's
    /// probability for steps of its template (`pick up the {}`, `place it in the {}`) goes
    /// to candidates that name objects the robot knows of but the table lacks: the
    /// instruction names a purple block and the table has none.
    pub refuse_absent: f64,
    /// The calibrated `q̂` of the prediction sets ([`crate::conformal`]); `None`: no
    /// sets, no asking.
    pub qhat: Option<f64>,
}

impl Default for LookaheadConfig {
    fn default() -> Self {
        LookaheadConfig {
            normalise: Normalise::Trie,
            choose: Choose::Descend,
            max_steps: 8,
            refuse_absent: 0.33,
            qhat: None,
        }
    }
}

/// A question for the user: at step `step` (0-based, counting the steps that ran), which
/// of `options` is meant.
#[derive(Clone, Debug, PartialEq)]
pub struct Question {
    /// The step it is about.
    pub step: usize,
    /// The steps the look-ahead plans before it.
    pub history: Vec<String>,
    /// The steps to choose from, likeliest first, each leading to another end.
    pub options: Vec<String>,
}

impl Question {
    /// In words: `which do you mean: 1. pick up the red block, 2. pick up the blue
    /// block?`, or with one option `do you mean: 1. pick up the red block?`.
    pub fn text(&self) -> String {
        let ask = match self.options.len() {
            1 => "do you mean",
            _ => "which do you mean",
        };
        let opts: Vec<String> = self
            .options
            .iter()
            .enumerate()
            .map(|(i, o)| format!("{}. {o}", i + 1))
            .collect();
        format!("{ask}: {}?", opts.join(", "))
    }
}

/// A user's answer: step `step` is `text`.
#[derive(Clone, Debug, PartialEq)]
pub struct Answer {
    /// The step it is about (as [`Question::step`]).
    pub step: usize,
    /// The chosen option.
    pub text: String,
}

/// The absent-object threshold for a tuned model (`scene-1` prompt), chosen on the
/// validation split of the generated corpus (docs/PLANNER.md).
pub const TUNED_REFUSE_ABSENT: f64 = 0.5;

impl LookaheadConfig {
    /// These settings with the thresholds chosen for a model prompted in `format`.
    pub fn for_format(self, format: crate::prompt::Format) -> LookaheadConfig {
        match format {
            crate::prompt::Format::FewShot => self,
            crate::prompt::Format::Scene => LookaheadConfig {
                refuse_absent: TUNED_REFUSE_ABSENT,
                ..self
            },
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
    /// The share of the model's probability for steps of its template that went to
    /// candidates naming absent objects (0 when none were asked about).
    pub absent_share: f64,
    /// Its prediction set, likeliest first (empty without a calibration).
    pub set: Vec<String>,
}

/// The plan played forward, and the verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct Lookahead {
    /// The steps chosen, "done" last when reached.
    pub steps: Vec<AheadStep>,
    /// Why the instruction is refused, or `None` to go ahead.
    pub refusal: Option<String>,
    /// What to ask before going ahead (only when not refused).
    pub question: Option<Question>,
}

/// Plays the plan forward from `table`. `candidates` are every candidate text (the
/// state's), `absent` the same templates filled with objects the table lacks (may be
/// empty); `score(history, texts)` is the language model's score of `texts` after the
/// steps so far. Each step is chosen among `candidates` alone, as the closed loop chooses
/// (or is the user's `answers` for it); with `absent` the step is scored a second time
/// among both, for [`LookaheadConfig::refuse_absent`].
pub fn look_ahead<E>(
    table: &Symbolic,
    candidates: &[String],
    absent: &[String],
    cfg: &LookaheadConfig,
    answers: &[Answer],
    mut score: impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, E>,
) -> Result<Lookahead, E> {
    let mut table = table.clone();
    let mut steps: Vec<AheadStep> = Vec::new();
    let mut history: Vec<String> = Vec::new();
    let mut question = None;
    let refusal = loop {
        let lps = score(&history, candidates)?;
        let scored = feasible_table(&table, &history, candidates, &lps, cfg.normalise);
        let answered = answers
            .iter()
            .find(|a| a.step == history.len())
            .and_then(|a| candidates.iter().position(|c| *c == a.text))
            .filter(|&i| scored[i].score > 0.0);
        let chosen = answered.or_else(|| cfg.choose.pick(&scored));
        let Some(b) = chosen.filter(|&b| scored[b].score > 0.0) else {
            break Some("no step the skills can do is left".to_string());
        };
        let text = candidates[b].clone();
        let probs = conformal::step_probs(&scored);
        let set = cfg
            .qhat
            .map(|q| conformal::set_of(&probs, q))
            .unwrap_or_default();
        let (absent_share, missing) = if absent.is_empty() || text == DONE {
            (0.0, None)
        } else {
            let all: Vec<String> = candidates.iter().chain(absent).cloned().collect();
            let lps_all = score(&history, &all)?;
            let (share, top) = absent_share_of(&text, &all, candidates.len(), &lps_all);
            (share, top.and_then(object_of))
        };
        steps.push(AheadStep {
            text: text.clone(),
            lp: lps[b],
            prob: scored[b].llm_prob,
            absent_share,
            set: set.iter().map(|&i| candidates[i].clone()).collect(),
        });
        if absent_share > cfg.refuse_absent {
            let what = missing.map_or_else(
                || "the instruction names an object that is not on the table".to_string(),
                |m| format!("there is no {m} on the table"),
            );
            break Some(format!(
                "refused: {what} (at step {} the language model puts {:.0}% of its probability \
                 on objects the table lacks, over {:.0}%)",
                steps.len(),
                100.0 * absent_share,
                100.0 * cfg.refuse_absent
            ));
        }
        if let (Some(_), None) = (cfg.qhat, answered) {
            let done = candidates.iter().position(|c| c == DONE);
            // "done" likely enough to be in the first step's set, but not the likeliest:
            // the model cannot tell whether anything is to be done, so it asks whether
            // the action it has in mind is meant ("none of these" refuses). ("done" the
            // likeliest refuses below.)
            let unsure =
                history.is_empty() && text != DONE && done.is_some_and(|d| set.contains(&d));
            let actions: Vec<usize> = set.into_iter().filter(|&i| Some(i) != done).collect();
            if actions.len() >= 2 || unsure {
                let options =
                    distinct_ends(&table, &history, candidates, &actions, cfg, &mut score)?;
                if options.len() >= 2 || (unsure && !options.is_empty()) {
                    question = Some(Question {
                        step: history.len(),
                        history: history.clone(),
                        options,
                    });
                    break None;
                }
            }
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
    Ok(Lookahead {
        steps,
        refusal,
        question,
    })
}

/// A step's score table with the symbolic table's feasibility (0 or 1) as the
/// affordance, and no block moved twice ([`rule_out_moved`]).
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

/// Of the `options` (indices into `candidates`, likeliest first), one for each end the
/// plan reaches when it takes that option and plays on greedily to "done": the options
/// worth asking about. An option whose plan does not end is left out.
fn distinct_ends<E, F>(
    table: &Symbolic,
    history: &[String],
    candidates: &[String],
    options: &[usize],
    cfg: &LookaheadConfig,
    score: &mut F,
) -> Result<Vec<String>, E>
where
    F: FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, E>,
{
    let mut ends: Vec<(Symbolic, String)> = Vec::new();
    for &i in options {
        let mut t = table.clone();
        let mut h = history.to_vec();
        if t.apply(&candidates[i]).is_err() {
            continue;
        }
        h.push(candidates[i].clone());
        let end = loop {
            if h.len() > cfg.max_steps {
                break None;
            }
            let lps = score(&h, candidates)?;
            let scored = feasible_table(&t, &h, candidates, &lps, cfg.normalise);
            let Some(b) = cfg.choose.pick(&scored).filter(|&b| scored[b].score > 0.0) else {
                break None;
            };
            if candidates[b] == DONE {
                break Some(t);
            }
            let _ = t.apply(&candidates[b]);
            h.push(candidates[b].clone());
        };
        if let Some(end) = end {
            if !ends.iter().any(|(e, _)| *e == end) {
                ends.push((end, candidates[i].clone()));
            }
        }
    }
    Ok(ends.into_iter().map(|(_, o)| o).collect())
}

/// [`look_ahead`] from a world state: its candidates (`skills` filled with its objects),
/// and with `with_absent` the same templates filled with objects it lacks.
pub fn look_ahead_state<E>(
    skills: &[SkillSpec],
    state: &WorldState,
    with_absent: bool,
    cfg: &LookaheadConfig,
    answers: &[Answer],
    score: impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, E>,
) -> Result<Lookahead, E> {
    let (present, absent): (Vec<Candidate>, Vec<Candidate>) =
        candidates(skills, state, with_absent)
            .into_iter()
            .partition(|c| c.present);
    let texts: Vec<String> = present.into_iter().map(|c| c.text).collect();
    let away: Vec<String> = absent.into_iter().map(|c| c.text).collect();
    look_ahead(
        &Symbolic::from_state(state),
        &texts,
        &away,
        cfg,
        answers,
        score,
    )
}

/// Of the probability (decoding constrained to `all`) of the candidates made from the
/// same template as `text` (`place it in the {} bowl`), the share of those from index
/// `present` on (the absent objects), and the likeliest of those.
fn absent_share_of<'a>(
    text: &str,
    all: &'a [String],
    present: usize,
    lps: &[CandidateLp],
) -> (f64, Option<&'a str>) {
    let key = template_of(text);
    let (mut total, mut away) = (0.0, 0.0);
    let mut top: Option<(f64, &str)> = None;
    for (i, (t, lp)) in all.iter().zip(lps).enumerate() {
        if template_of(t) == key {
            let p = lp.constrained.exp();
            total += p;
            if i >= present {
                away += p;
                if top.is_none_or(|(q, _)| p > q) {
                    top = Some((p, t.as_str()));
                }
            }
        }
    }
    let share = if total > 0.0 { away / total } else { 0.0 };
    (share, top.map(|(_, t)| t))
}

/// The object a skill text names (`pick up the purple block` → `purple block`).
fn object_of(text: &str) -> Option<String> {
    match Task::parse(text)? {
        Task::Pick(x) | Task::PlaceIn(x) | Task::PlaceOn(x) => Some(x),
        Task::PlaceAt(_) => None,
    }
}

/// A candidate text with its colour word (an object's) replaced by `{}`.
fn template_of(text: &str) -> String {
    text.split_whitespace()
        .map(|w| {
            if sayzen_schemas::vocab::rgb(w).is_some() {
                "{}"
            } else {
                w
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use sayzen_schemas::ScoredCandidate;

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
        let la = look_ahead(&table(), &texts(), &[], &cfg, &[], scripted(plan)).unwrap();
        assert_eq!(la.refusal, None);
        let chosen: Vec<&str> = la.steps.iter().map(|s| s.text.as_str()).collect();
        assert_eq!(
            chosen,
            ["pick up the red block", "place it in the green bowl", DONE]
        );
    }

    #[test]
    fn a_step_whose_object_is_absent_refuses_before_anything_moves() {
        let cfg = LookaheadConfig::default();
        // After the pick the model wants a purple bowl, which the table lacks.
        let plan = vec![
            ("pick up the red block", 0.0),
            ("place it in the purple bowl", 0.0),
            (DONE, 0.0),
        ];
        let absent = vec!["place it in the purple bowl".to_string()];
        let la = look_ahead(&table(), &texts(), &absent, &cfg, &[], scripted(plan)).unwrap();
        let reason = la.refusal.unwrap_or_default();
        assert!(reason.contains("step 2"), "{reason}");
        // The refusal names what is missing.
        assert!(
            reason.starts_with("refused: there is no purple bowl on the table"),
            "{reason}"
        );
        assert!(la.steps[1].absent_share > 0.9);
        // The first step's object is on the table: no share went to absent ones.
        assert_eq!(la.steps[0].absent_share, 0.0);
    }

    #[test]
    fn descend_decides_the_kind_of_step_by_its_whole_mass() {
        use crate::select::descend;
        let row = |text: &str, score: f64| ScoredCandidate {
            text: text.into(),
            llm_logprob: 0.0,
            llm_prob: score,
            affordance: 1.0,
            score,
        };
        // "done" is the single best candidate, but placing is likelier than ending.
        let table = vec![
            row("place it in the red bowl", 0.25),
            row("place it in the blue bowl", 0.1),
            row("place it on the red block", 0.05),
            row(DONE, 0.3),
        ];
        assert_eq!(descend(&table), Some(0));
        assert_eq!(crate::select::best(&table), Some(3));
        // Within "place it in the …", the best bowl.
        let table = vec![
            row("place it in the red bowl", 0.1),
            row("place it on the blue block", 0.15),
            row("place it in the blue bowl", 0.12),
        ];
        assert_eq!(descend(&table), Some(2));
        assert_eq!(descend(&[]), None);
    }

    #[test]
    fn done_first_refuses_and_infeasible_steps_are_never_chosen() {
        let cfg = LookaheadConfig::default();
        let la = look_ahead(
            &table(),
            &texts(),
            &[],
            &cfg,
            &[],
            scripted(vec![(DONE, 0.0)]),
        )
        .unwrap();
        assert!(la.refusal.is_some());
        // The model wants to place first; the table cannot, so it picks.
        let plan = vec![("place it in the green bowl", 0.0)];
        let la = look_ahead(&table(), &texts(), &[], &cfg, &[], scripted(plan)).unwrap();
        assert_eq!(la.steps[0].text, "pick up the red block");
    }

    #[test]
    fn a_plan_that_never_ends_is_refused() {
        // One block, moved once: a budget of one step cannot hold pick and place.
        let cfg = LookaheadConfig {
            max_steps: 1,
            ..Default::default()
        };
        // Never "done".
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
        let la = look_ahead(&table(), &texts(), &[], &cfg, &[], score).unwrap();
        assert!(la.refusal.unwrap().contains("within 1 steps"));
    }

    /// Red and blue blocks beside a green bowl, and their candidates.
    fn two() -> (Symbolic, Vec<String>) {
        let table = Symbolic::new(&["red block".into(), "blue block".into(), "green bowl".into()]);
        let texts = [
            "pick up the red block",
            "pick up the blue block",
            "place it in the green bowl",
            DONE,
        ]
        .map(String::from)
        .to_vec();
        (table, texts)
    }

    /// First a pick, the model split between the blocks as `first` says (red, blue,
    /// done); then the place; then "done" once `picks` picks have been placed.
    fn split(
        first: [f64; 3],
        picks: usize,
    ) -> impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, ()> {
        move |h, texts| {
            let placed = h.iter().filter(|s| s.starts_with("place")).count();
            let holding = h.last().is_some_and(|s| s.starts_with("pick"));
            let want: Vec<f64> = if holding {
                vec![0.01, 0.01, 0.97, 0.01]
            } else if placed >= picks {
                vec![0.01, 0.01, 0.01, 0.97]
            } else if placed == 0 {
                vec![first[0], first[1], 0.001, first[2]]
            } else {
                // The block not yet placed.
                let red_done = h.iter().any(|s| s.contains("red"));
                if red_done {
                    vec![0.01, 0.97, 0.01, 0.01]
                } else {
                    vec![0.97, 0.01, 0.01, 0.01]
                }
            };
            Ok(texts
                .iter()
                .zip(want)
                .map(|(_, p)| lp(p.ln(), 0.0))
                .collect())
        }
    }

    #[test]
    fn a_set_of_actions_with_different_ends_asks_and_an_answer_pins_its_step() {
        let (table, texts) = two();
        let cfg = LookaheadConfig {
            qhat: Some(0.7),
            ..Default::default()
        };
        let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.45, 0.45, 0.1], 1)).unwrap();
        assert_eq!(la.refusal, None);
        let q = la.question.expect("a question");
        assert_eq!(q.step, 0);
        assert_eq!(
            q.options,
            ["pick up the red block", "pick up the blue block"]
        );
        assert_eq!(la.steps[0].set, q.options);
        assert!(q
            .text()
            .contains("1. pick up the red block, 2. pick up the blue block"));
        let answer = Answer {
            step: 0,
            text: "pick up the blue block".into(),
        };
        let la = look_ahead(
            &table,
            &texts,
            &[],
            &cfg,
            &[answer],
            split([0.45, 0.45, 0.1], 1),
        )
        .unwrap();
        assert_eq!((la.refusal, la.question), (None, None));
        let chosen: Vec<&str> = la.steps.iter().map(|s| s.text.as_str()).collect();
        assert_eq!(
            chosen,
            ["pick up the blue block", "place it in the green bowl", DONE]
        );
        // Without a calibration the same scores never ask.
        let la = look_ahead(
            &table,
            &texts,
            &[],
            &LookaheadConfig::default(),
            &[],
            split([0.45, 0.45, 0.1], 1),
        )
        .unwrap();
        assert_eq!(la.question, None);
    }

    #[test]
    fn two_orders_of_one_end_are_no_question_and_done_in_the_first_set_asks_or_refuses() {
        let (table, texts) = two();
        let cfg = LookaheadConfig {
            qhat: Some(0.7),
            ..Default::default()
        };
        // Both blocks into the bowl, in either order: the same end.
        let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.5, 0.49, 0.01], 2)).unwrap();
        assert_eq!(
            (la.refusal.clone(), la.question.clone()),
            (None, None),
            "{la:?}"
        );
        assert_eq!(la.steps.len(), 5);
        // "done" likely enough to be in the first step's set beside a pick: is the pick
        // meant at all?
        let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.6, 0.0, 0.4], 1)).unwrap();
        let q = la.question.expect("a question");
        assert_eq!(q.options, ["pick up the red block"]);
        assert_eq!(q.text(), "do you mean: 1. pick up the red block?");
        // "done" the likeliest: refused.
        let la = look_ahead(&table, &texts, &[], &cfg, &[], split([0.3, 0.0, 0.7], 1)).unwrap();
        assert!(
            la.refusal
                .as_deref()
                .is_some_and(|r| r.contains("\"done\"")),
            "{la:?}"
        );
    }
}
