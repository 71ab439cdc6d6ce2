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

use crate::conformal::{self, feasible_table};
use crate::llm::CandidateLp;
use crate::prompt::{candidates, Candidate};
use crate::select::{Choose, Normalise, DONE};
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
    /// Ask "do you mean …?" when "done" is in the first step's set beside the step the
    /// model would take (with sets only); off: only sets of two or more actions ask.
    pub ask_unsure: bool,
}

impl Default for LookaheadConfig {
    fn default() -> Self {
        LookaheadConfig {
            normalise: Normalise::Trie,
            choose: Choose::Descend,
            max_steps: 8,
            refuse_absent: 0.33,
            qhat: None,
            ask_unsure: true,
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
        if let Some(why) = table.beyond_limit(&text) {
            break Some(format!("refused: {why}"));
        }
        if absent_share > cfg.refuse_absent {
            break Some(absent_refusal(
                missing,
                steps.len(),
                absent_share,
                cfg.refuse_absent,
            ));
        }
        if let (Some(_), None) = (cfg.qhat, answered) {
            question = question_about(&table, &history, candidates, &text, set, cfg, &mut score)?;
            if question.is_some() {
                break None;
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

/// The question to ask about the step after `history`, whose prediction set is `set`
/// and whose choice is `text`: two or more actions in the set that end in different
/// tables; or "done" in the first step's set beside the action the model would take,
/// likely enough but not the likeliest: the model cannot tell whether anything is to be
/// done, so it asks whether that action is meant ("none of these" refuses; "done" the
/// likeliest refuses in [`look_ahead`]).
fn question_about<E, F>(
    table: &Symbolic,
    history: &[String],
    candidates: &[String],
    text: &str,
    set: Vec<usize>,
    cfg: &LookaheadConfig,
    score: &mut F,
) -> Result<Option<Question>, E>
where
    F: FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, E>,
{
    let done = candidates.iter().position(|c| c == DONE);
    let unsure = cfg.ask_unsure
        && history.is_empty()
        && text != DONE
        && done.is_some_and(|d| set.contains(&d));
    let actions: Vec<usize> = set.into_iter().filter(|&i| Some(i) != done).collect();
    if actions.len() < 2 && !unsure {
        return Ok(None);
    }
    let options = distinct_ends(table, history, candidates, &actions, cfg, score)?;
    Ok(
        (options.len() >= 2 || (unsure && !options.is_empty())).then(|| Question {
            step: history.len(),
            history: history.to_vec(),
            options,
        }),
    )
}

/// Why an instruction is refused when step `step` put `share` (over `limit`) of the
/// model's probability on objects the table lacks, naming the likeliest (`missing`).
fn absent_refusal(missing: Option<String>, step: usize, share: f64, limit: f64) -> String {
    let what = missing.map_or_else(
        || "the instruction names an object that is not on the table".to_string(),
        |m| format!("there is no {m} on the table"),
    );
    format!(
        "refused: {what} (at step {step} the language model puts {:.0}% of its probability \
         on objects the table lacks, over {:.0}%)",
        100.0 * share,
        100.0 * limit
    )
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
mod tests;
