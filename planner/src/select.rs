//! SayCan selection (Ahn et al. 2022) as a pure state machine: events in, commands out.
//!
//! Every step scores each candidate skill text `c` as `p_LLM(c | instruction, steps so
//! far) × affordance(c | state)`, where `p_LLM` is the language model's likelihood of
//! `c` normalised over the candidates (a softmax of the log-likelihoods, optionally
//! length-normalised), and runs the best. "done" is a candidate with affordance 1 and
//! ends the plan. The plan fails when a step fails more often than the retry budget
//! allows or when the step budget runs out; an instruction whose best first step scores
//! under the refusal threshold is refused before anything moves.
//!
//! No clock, no network, no randomness: the actor feeds it events and carries out its
//! commands.

use sayzen_schemas::vocab::Task;
use sayzen_schemas::{Outcome, PlanState, PlanStep, ScoredCandidate};

use crate::llm::CandidateLp;

pub use sayzen_schemas::vocab::DONE;

/// How the language model's log-likelihoods become a distribution over candidates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Normalise {
    /// Softmax of each candidate's summed token log-probabilities.
    Sum,
    /// Softmax of each candidate's mean token log-probability (length-normalised).
    Mean,
    /// The probability of decoding constrained to the candidates: at each token, the
    /// model's distribution renormalised over the tokens some candidate continues with
    /// ([`CandidateLp::constrained`]).
    Trie,
}

impl Normalise {
    /// `sum`, `mean` or `trie`.
    pub fn parse(name: &str) -> Option<Normalise> {
        match name {
            "sum" => Some(Normalise::Sum),
            "mean" => Some(Normalise::Mean),
            "trie" => Some(Normalise::Trie),
            _ => None,
        }
    }
}

/// How one step is chosen from its score table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Choose {
    /// The candidate with the highest combined score ([`best`]).
    Best,
    /// Word by word down the candidates' texts, each time into the branch whose combined
    /// scores sum highest ([`descend`]): "pick", "place" or "done" first, then which
    /// object.
    Descend,
}

impl Choose {
    /// `best` or `descend`.
    pub fn parse(name: &str) -> Option<Choose> {
        match name {
            "best" => Some(Choose::Best),
            "descend" => Some(Choose::Descend),
            _ => None,
        }
    }

    /// The index of the chosen candidate; `None` for an empty table.
    pub fn pick(self, table: &[ScoredCandidate]) -> Option<usize> {
        match self {
            Choose::Best => best(table),
            Choose::Descend => descend(table),
        }
    }
}

/// Selection settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SelectConfig {
    /// Log-likelihood normalisation.
    pub normalise: Normalise,
    /// How the step is chosen from the table.
    pub choose: Choose,
    /// Most steps a plan may run (not counting "done").
    pub max_steps: usize,
    /// Failed steps a plan survives; one more fails it.
    pub retries: u32,
    /// A first step whose combined score is below this refuses the instruction.
    pub refuse_below: f64,
}

impl Default for SelectConfig {
    fn default() -> Self {
        SelectConfig {
            normalise: Normalise::Trie,
            choose: Choose::Descend,
            max_steps: 8,
            retries: 2,
            refuse_below: 0.05,
        }
    }
}

/// One candidate's inputs to the score.
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateInput {
    /// The skill text, or [`DONE`].
    pub text: String,
    /// Summed log-probability of its tokens after the prompt.
    pub logprob: f64,
    /// How many tokens it has (at least 1).
    pub tokens: usize,
    /// Log-probability under decoding constrained to the candidates.
    pub constrained: f64,
    /// Affordance in `[0, 1]` (1 for [`DONE`]).
    pub affordance: f64,
}

/// The inputs of one step's candidates, in order: their texts, the language model's
/// (log-probability, tokens) and the skills' affordances; "done" is always feasible.
pub fn candidate_inputs(
    texts: Vec<String>,
    llm: &[CandidateLp],
    affordance: &[f64],
) -> Vec<CandidateInput> {
    texts
        .into_iter()
        .zip(llm)
        .zip(affordance)
        .map(|((text, lp), &a)| CandidateInput {
            affordance: if text == DONE { 1.0 } else { a },
            text,
            logprob: lp.logprob,
            tokens: lp.tokens,
            constrained: lp.constrained,
        })
        .collect()
}

/// Rules "done" out of a step (affordance 0). Whether to refuse an instruction is the
/// look-ahead's call ([`crate::lookahead`]): once it has let a plan go ahead, "done" is
/// no first step.
pub fn rule_out_done(inputs: &mut [CandidateInput]) {
    for c in inputs.iter_mut().filter(|c| c.text == DONE) {
        c.affordance = 0.0;
    }
}

/// Rules out (affordance 0) picking up a block that this plan has already put somewhere:
/// a plan moves each block once. (Without it a tuned model that did not see the verb
/// of "gather all the blocks in the bowl" went on picking blocks out of the bowl after
/// the last one was in; no gold plan of the corpus moves a block twice.)
pub fn rule_out_moved(inputs: &mut [CandidateInput], history: &[String]) {
    let placed = placed_by(history);
    for c in inputs.iter_mut() {
        if matches!(Task::parse(&c.text), Some(Task::Pick(b)) if placed.contains(&b)) {
            c.affordance = 0.0;
        }
    }
}

/// The blocks that `history`'s steps picked up and then put down.
pub fn placed_by(history: &[String]) -> Vec<String> {
    let (mut held, mut placed): (Option<String>, Vec<String>) = (None, Vec::new());
    for task in history.iter().filter_map(|s| Task::parse(s)) {
        match task {
            Task::Pick(b) => held = Some(b),
            _ => placed.extend(held.take()),
        }
    }
    placed
}

/// The score table of one step, in candidate order.
pub fn score_table(inputs: &[CandidateInput], normalise: Normalise) -> Vec<ScoredCandidate> {
    let logits: Vec<f64> = inputs
        .iter()
        .map(|c| match normalise {
            Normalise::Sum => c.logprob,
            Normalise::Mean => c.logprob / c.tokens.max(1) as f64,
            Normalise::Trie => c.constrained,
        })
        .collect();
    let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let exp: Vec<f64> = logits.iter().map(|l| (l - max).exp()).collect();
    let sum: f64 = exp.iter().sum();
    inputs
        .iter()
        .zip(exp)
        .map(|(c, e)| {
            let p = if sum > 0.0 && sum.is_finite() {
                e / sum
            } else {
                0.0
            };
            let a = if c.affordance.is_finite() {
                c.affordance.clamp(0.0, 1.0)
            } else {
                0.0
            };
            ScoredCandidate {
                text: c.text.clone(),
                llm_logprob: c.logprob,
                llm_prob: p,
                affordance: a,
                score: p * a,
            }
        })
        .collect()
}

/// Index of the best candidate (the first of equals); `None` for an empty table.
pub fn best(table: &[ScoredCandidate]) -> Option<usize> {
    best_of(table, 0..table.len())
}

/// The candidate reached by walking down the texts' words: among the candidates that
/// share the words chosen so far, group them by their next word and follow the group
/// whose combined scores sum highest (the first of equals), until one candidate is left
/// or the group's texts end. A step's kind (one word, "pick", "place" or "done") is so
/// decided by the mass of all its candidates, not by its single best: "done" is one
/// candidate, "place it …" many that share the model's probability of placing.
pub fn descend(table: &[ScoredCandidate]) -> Option<usize> {
    let words: Vec<Vec<&str>> = table
        .iter()
        .map(|c| c.text.split_whitespace().collect())
        .collect();
    let mut alive: Vec<usize> = (0..table.len()).collect();
    let mut depth = 0;
    while alive.len() > 1 {
        // The texts that end here compete as their own group.
        let mut groups: Vec<(Option<&str>, Vec<usize>, f64)> = Vec::new();
        for &i in &alive {
            let w = words[i].get(depth).copied();
            match groups.iter_mut().find(|g| g.0 == w) {
                Some(g) => {
                    g.1.push(i);
                    g.2 += table[i].score;
                }
                None => groups.push((w, vec![i], table[i].score)),
            }
        }
        let mut top = 0;
        for (k, g) in groups.iter().enumerate() {
            if g.2 > groups[top].2 {
                top = k;
            }
        }
        let (w, members, _) = groups.swap_remove(top);
        if w.is_none() {
            return best_of(table, members);
        }
        alive = members;
        depth += 1;
    }
    alive.first().copied()
}

/// The first of the highest-scoring candidates among `among`.
fn best_of(table: &[ScoredCandidate], among: impl IntoIterator<Item = usize>) -> Option<usize> {
    let mut b: Option<usize> = None;
    for i in among {
        if b.is_none_or(|k| table[i].score > table[k].score) {
            b = Some(i);
        }
    }
    b
}

/// What happened, as the plan learns it.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The candidates of the next step, scored.
    Scored(Vec<ScoredCandidate>),
    /// The running step ended.
    StepFinished(Outcome),
    /// A user cancelled the plan.
    Cancel,
    /// The look-ahead found the plan cannot be carried out: refuse before anything moves
    /// (only before the first step).
    Refuse(String),
}

/// What the actor is to do next.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Score the next step's candidates (re-read state and affordances first).
    Score,
    /// Run step `index`: the skill text `text`.
    Start {
        /// Index of the step.
        index: usize,
        /// The skill text.
        text: String,
    },
    /// The plan has ended in this state (cancel any running goal first when cancelled).
    Finish(PlanState),
}

/// An event the plan cannot take in its state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("plan is {state}: cannot take {event}")]
pub struct WrongState {
    /// The plan's state.
    pub state: String,
    /// The event.
    pub event: String,
}

/// One plan's selection.
#[derive(Clone, Debug)]
pub struct Plan {
    cfg: SelectConfig,
    state: PlanState,
    steps: Vec<PlanStep>,
    failures: u32,
    /// The text the next table's choice is, when it can be done (a user's answer).
    preferred: Option<String>,
}

impl Plan {
    /// A plan that starts by scoring its first step.
    pub fn new(cfg: SelectConfig) -> (Plan, Command) {
        let plan = Plan {
            cfg,
            state: PlanState::Planning,
            steps: Vec::new(),
            failures: 0,
            preferred: None,
        };
        (plan, Command::Score)
    }

    /// Its state.
    pub fn state(&self) -> &PlanState {
        &self.state
    }

    /// Its steps so far, with their score tables and outcomes.
    pub fn steps(&self) -> &[PlanStep] {
        &self.steps
    }

    /// Whether it has ended.
    pub fn is_done(&self) -> bool {
        matches!(
            self.state,
            PlanState::Succeeded | PlanState::Failed { .. } | PlanState::Cancelled
        )
    }

    fn finish(&mut self, state: PlanState) -> Command {
        self.state = state.clone();
        Command::Finish(state)
    }

    fn wrong(&self, event: &Event) -> WrongState {
        WrongState {
            state: format!("{:?}", self.state),
            event: match event {
                Event::Scored(_) => "a score table".into(),
                Event::StepFinished(o) => format!("a step result ({o:?})"),
                Event::Cancel => "a cancel".into(),
                Event::Refuse(_) => "a refusal".into(),
            },
        }
    }

    /// Takes `event`; says what to do next. An event that does not fit the state (a
    /// result while planning, anything after the end) changes nothing and is an error.
    pub fn handle(&mut self, event: Event) -> Result<Command, WrongState> {
        if self.is_done() {
            return Err(self.wrong(&event));
        }
        match (event, self.state.clone()) {
            (Event::Cancel, _) => Ok(self.finish(PlanState::Cancelled)),
            (Event::Refuse(reason), PlanState::Planning) if self.steps.is_empty() => {
                Ok(self.finish(PlanState::Failed { reason }))
            }
            (Event::Scored(table), PlanState::Planning) => Ok(self.choose(table)),
            (Event::StepFinished(outcome), PlanState::Executing { step }) => {
                if let Some(s) = self.steps.get_mut(step) {
                    s.outcome = Some(outcome);
                }
                match outcome {
                    Outcome::Succeeded => {
                        self.state = PlanState::Planning;
                        Ok(Command::Score)
                    }
                    Outcome::Cancelled => Ok(self.finish(PlanState::Cancelled)),
                    Outcome::Failed => {
                        self.failures += 1;
                        if self.failures > self.cfg.retries {
                            let text = self.steps.get(step).map(|s| s.text.clone());
                            Ok(self.finish(PlanState::Failed {
                                reason: format!(
                                    "step {} ({}) failed; {} failed steps, {} allowed",
                                    step + 1,
                                    text.unwrap_or_default(),
                                    self.failures,
                                    self.cfg.retries
                                ),
                            }))
                        } else {
                            self.state = PlanState::Planning;
                            Ok(Command::Score)
                        }
                    }
                }
            }
            (event, _) => Err(self.wrong(&event)),
        }
    }

    /// Makes the next table's choice `text` (a user's answer) when it is there and
    /// scores above 0; `None`: the table chooses.
    pub fn prefer(&mut self, text: Option<String>) {
        self.preferred = text;
    }

    fn choose(&mut self, table: Vec<ScoredCandidate>) -> Command {
        let preferred = self
            .preferred
            .take()
            .and_then(|p| table.iter().position(|c| c.text == p && c.score > 0.0));
        let user_chose = preferred.is_some();
        let Some(b) = preferred.or_else(|| self.cfg.choose.pick(&table)) else {
            return self.finish(PlanState::Failed {
                reason: "no candidates to choose from".into(),
            });
        };
        let chosen = table[b].clone();
        let first = self.steps.is_empty();
        if chosen.text == DONE {
            let step = PlanStep {
                text: DONE.into(),
                candidates: table,
                outcome: None,
                goal_id: None,
            };
            self.steps.push(step);
            return if first {
                self.finish(PlanState::Failed {
                    reason: "refused: the best first step is \"done\"".into(),
                })
            } else {
                self.finish(PlanState::Succeeded)
            };
        }
        // A step the user chose is held to its affordance alone: the language model
        // asked because it could not tell.
        let low = match user_chose {
            true => chosen.affordance < self.cfg.refuse_below,
            false => chosen.score < self.cfg.refuse_below,
        };
        if low {
            let reason = if first {
                format!(
                    "refused: the best first step, \"{}\", scores {:.3} (below {:.3})",
                    chosen.text, chosen.score, self.cfg.refuse_below
                )
            } else {
                format!(
                    "stuck: the best next step, \"{}\", scores {:.3} (below {:.3})",
                    chosen.text, chosen.score, self.cfg.refuse_below
                )
            };
            return self.finish(PlanState::Failed { reason });
        }
        let ran = self.steps.iter().filter(|s| s.text != DONE).count();
        if ran >= self.cfg.max_steps {
            return self.finish(PlanState::Failed {
                reason: format!("step budget of {} spent", self.cfg.max_steps),
            });
        }
        let index = self.steps.len();
        self.steps.push(PlanStep {
            text: chosen.text.clone(),
            candidates: table,
            outcome: None,
            goal_id: None,
        });
        self.state = PlanState::Executing { step: index };
        Command::Start {
            index,
            text: chosen.text,
        }
    }

    /// Records the goal id step `index` runs as.
    pub fn set_goal(&mut self, index: usize, goal_id: &str) {
        if let Some(s) = self.steps.get_mut(index) {
            s.goal_id = Some(goal_id.to_string());
        }
    }
}

#[cfg(test)]
mod tests;
