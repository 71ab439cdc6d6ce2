//! One plan's whole closed loop as a sans-io state machine: it says what to do next
//! ([`Request`]: describe the skills, read the state, look ahead, ask affordances, score
//! these texts after this history, run this skill goal, read the final world) and takes
//! what came of it as an [`Input`]. Every decision of a plan is made here: the
//! look-ahead run once before the first step, "done" ruled out until a step has
//! succeeded, which skill runs a chosen text, retries, refusals, cancel, the success
//! check at the end. Along the way it hands out [`Note`]s: the plan's status for the
//! book and the events for `planner/events`.
//!
//! No clock, no network: the planner actor performs the requests (on zenoh, with the
//! language model on its blocking pool) and feeds the answers back; the tests below feed
//! them by hand.

use sayzen_schemas::vocab::{self, Predicate, DONE, SKILLS};
use sayzen_schemas::{
    Header, Outcome, PlanEventKind, PlanState, PlanStatus, ScoredCandidate, ScoringInfo, SkillSpec,
    WorldState,
};

use crate::llm::CandidateLp;
use crate::lookahead::{look_ahead_state, Answer, Lookahead, LookaheadConfig, Question};
use crate::prompt::{self, Candidate};
use crate::select::{
    self, candidate_inputs, rule_out_done, rule_out_moved, score_table, Plan, SelectConfig,
};

mod messages;
use messages::input_name;
pub use messages::{AffordanceAsk, GoalOrder, Input, Note, Request, Step, WrongInput};

/// How a planner plans.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanConfig {
    /// SayCan selection.
    pub select: SelectConfig,
    /// The look-ahead before the first step (`None`: no look-ahead).
    pub lookahead: Option<LookaheadConfig>,
    /// Ask the skills' affordances (false: the language model alone, every affordance 1).
    pub affordances: bool,
    /// The model and settings, as `planner/events` reports them for `sayzen verify`.
    pub scoring: ScoringInfo,
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            select: SelectConfig::default(),
            lookahead: Some(LookaheadConfig::default()),
            affordances: true,
            scoring: ScoringInfo {
                normalise: "trie".into(),
                affordances: true,
                choose: "descend".into(),
                ..Default::default()
            },
        }
    }
}

/// Affordance answers that do not match what was asked (a plan fails with it).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AffordanceMismatch {
    /// Answers for another number of skills.
    #[error("{answers} affordance answers for {skills} skills")]
    Skills {
        /// Answers.
        answers: usize,
        /// Skills asked.
        skills: usize,
    },
    /// A skill's answers for another number of candidates.
    #[error("skill {skill} answered {answers} affordances for {candidates} candidates")]
    Candidates {
        /// The skill.
        skill: String,
        /// Its answers.
        answers: usize,
        /// Candidates asked.
        candidates: usize,
    },
}

/// Checks an instruction as it arrives: its text (see [`prompt::check_instruction`]) and
/// its success predicates. Returns the trimmed text and the parsed predicates.
pub fn check_instruction(
    text: &str,
    success: &[String],
) -> Result<(String, Vec<Predicate>), prompt::InstructionError> {
    let text = prompt::check_instruction(text)?;
    let preds = success
        .iter()
        .map(|p| Predicate::parse(p))
        .collect::<Result<_, _>>()?;
    Ok((text.to_string(), preds))
}

/// The look-ahead to run before the first step: everything it needs but the model.
#[derive(Clone, Debug, PartialEq)]
pub struct LookAheadJob {
    /// The skills' specs.
    pub skills: Vec<SkillSpec>,
    /// The world now.
    pub state: WorldState,
    /// Whether to also ask about objects the table lacks.
    pub absent: bool,
    /// Its settings.
    pub config: LookaheadConfig,
    /// The user's answers so far.
    pub answers: Vec<Answer>,
}

impl LookAheadJob {
    /// The table's objects as the prompt names them ([`prompt::scene_of`]).
    pub fn scene(&self) -> Vec<String> {
        prompt::scene_of(&self.state)
    }

    /// Runs it with `score(history, texts)`, the language model's scores.
    pub fn run<E>(
        &self,
        score: impl FnMut(&[String], &[String]) -> Result<Vec<CandidateLp>, E>,
    ) -> Result<Lookahead, E> {
        look_ahead_state(
            &self.skills,
            &self.state,
            self.absent,
            &self.config,
            &self.answers,
            score,
        )
    }
}

/// One plan's closed loop.
#[derive(Clone, Debug)]
pub struct PlanLoop {
    plan_id: String,
    instruction: String,
    success: Vec<Predicate>,
    cfg: PlanConfig,
    plan: Plan,
    skills: Vec<SkillSpec>,
    /// The steps that succeeded, in order, and failed ones whose effect the world shows
    /// anyway (a pick whose skill died after its grasp): what the language model is
    /// shown as done.
    history: Vec<String>,
    /// The block held at the last state read.
    held: Option<String>,
    /// The last step, when it failed, and the block held when it began: checked against
    /// the next state read.
    failed: Option<(String, Option<String>)>,
    /// What the last table was scored after, and whether "done" was ruled out of it.
    scored_after: (Vec<String>, bool),
    /// The table's objects, from the last state read.
    scene: Vec<String>,
    looked_ahead: bool,
    /// The candidates of the step being scored, and their affordances.
    candidates: Vec<Candidate>,
    affordance: Vec<f64>,
    /// The candidates of the last scored step (which skill runs each).
    last: Vec<Candidate>,
    /// The user's answers to the look-ahead's questions: the step each pins.
    answers: Vec<Answer>,
    /// The look-ahead asked about, run again once answered.
    asked: Option<LookAheadJob>,
    waiting: Request,
}

impl PlanLoop {
    /// A plan for `instruction` (checked, see [`check_instruction`]) whose `success`
    /// predicates are checked when it ends with "done"; returns it with its first
    /// request.
    pub fn new(
        plan_id: &str,
        instruction: &str,
        success: Vec<Predicate>,
        cfg: PlanConfig,
    ) -> (PlanLoop, Request) {
        let (plan, _) = Plan::new(cfg.select.clone());
        let first = Request::Describe(SKILLS.iter().map(|s| s.to_string()).collect());
        let me = PlanLoop {
            plan_id: plan_id.to_string(),
            instruction: instruction.to_string(),
            success,
            cfg,
            plan,
            skills: Vec::new(),
            history: Vec::new(),
            held: None,
            failed: None,
            scored_after: (Vec::new(), false),
            scene: Vec::new(),
            looked_ahead: false,
            candidates: Vec::new(),
            affordance: Vec::new(),
            last: Vec::new(),
            answers: Vec::new(),
            asked: None,
            waiting: first.clone(),
        };
        (me, first)
    }

    /// The plan's id.
    pub fn plan_id(&self) -> &str {
        &self.plan_id
    }

    /// The plan's status now.
    pub fn status(&self, state: PlanState) -> PlanStatus {
        PlanStatus {
            header: Header::new("planner"),
            plan_id: self.plan_id.clone(),
            instruction: self.instruction.clone(),
            state,
            steps: self.plan.steps().to_vec(),
        }
    }

    /// Whether the plan has ended.
    pub fn is_finished(&self) -> bool {
        matches!(self.waiting, Request::Finished(_))
    }

    /// Takes what came of the last request (or a cancel); says what to do next. An
    /// input that does not answer the request changes nothing and is an error.
    pub fn handle(&mut self, input: Input) -> Result<Step, WrongInput> {
        let mut notes = Vec::new();
        let next = match (input, self.waiting.clone()) {
            (_, Request::Finished(_)) => return Err(self.wrong("anything")),
            // Too late to cancel: the goal is being cancelled, or the plan has ended
            // and only its check is left.
            (Input::Cancel, Request::CancelGoal(_) | Request::FinalWorld) => {
                return Err(self.wrong("a cancel"))
            }
            (Input::Failed(reason), _) => self.end(PlanState::Failed { reason }, &mut notes),
            (Input::Cancel, Request::StartGoal(g) | Request::AwaitGoal(g)) => {
                Request::CancelGoal(g)
            }
            (Input::Cancel, _) => {
                let cmd = self.plan.handle(select::Event::Cancel);
                self.follow(cmd, &mut notes)
            }
            (Input::Described(specs), Request::Describe(_)) => {
                self.skills = specs;
                notes.push(Note::Status(self.status(PlanState::Planning)));
                notes.push(Note::Event(PlanEventKind::PlanStarted {
                    instruction: self.instruction.clone(),
                    scoring: self.cfg.scoring.clone(),
                }));
                Request::ReadState
            }
            (Input::State(state), Request::ReadState) => self.on_state(state),
            (Input::LookedAhead(ahead), Request::LookAhead(job)) => {
                match (ahead.refusal, ahead.question) {
                    (Some(reason), _) => {
                        let cmd = self.plan.handle(select::Event::Refuse(reason));
                        self.follow(cmd, &mut notes)
                    }
                    (None, Some(q)) => self.ask_user(q, *job, &mut notes),
                    (None, None) => self.ask_affordances(),
                }
            }
            (Input::Answer(choice), Request::AwaitAnswer(q)) => {
                self.on_answer(choice, q, &mut notes)?
            }
            (Input::Affordances(values), Request::Affordances(asks)) => {
                match self.scatter(&asks, values) {
                    Ok(()) => self.ask_scores(),
                    Err(e) => {
                        let reason = e.to_string();
                        self.end(PlanState::Failed { reason }, &mut notes)
                    }
                }
            }
            (Input::Scores(lp), Request::Score { .. }) => self.on_scores(&lp, &mut notes),
            (Input::GoalStarted { instance }, Request::StartGoal(g)) => {
                notes.push(Note::Event(PlanEventKind::StepStarted {
                    index: g.index,
                    goal_id: g.goal_id.clone(),
                    instance,
                }));
                Request::AwaitGoal(g)
            }
            (
                Input::GoalEnded { outcome, reason },
                Request::StartGoal(g) | Request::AwaitGoal(g) | Request::CancelGoal(g),
            ) => {
                notes.push(Note::Event(PlanEventKind::StepFinished {
                    index: g.index,
                    outcome,
                    reason,
                }));
                match outcome {
                    Outcome::Succeeded => self.history.push(g.text),
                    Outcome::Failed => self.failed = Some((g.text, self.held.clone())),
                    Outcome::Cancelled => {}
                }
                let cmd = self.plan.handle(select::Event::StepFinished(outcome));
                self.follow(cmd, &mut notes)
            }
            (Input::FinalState(world), Request::FinalWorld) => {
                let unmet: Vec<String> = self
                    .success
                    .iter()
                    .filter(|p| !p.holds(&world))
                    .map(|p| p.to_string())
                    .collect();
                let state = if unmet.is_empty() {
                    PlanState::Succeeded
                } else {
                    PlanState::Failed {
                        reason: format!(
                            "the plan ended with done, but {} does not hold",
                            unmet.join(", ")
                        ),
                    }
                };
                self.end(state, &mut notes)
            }
            (input, _) => return Err(self.wrong(input_name(&input))),
        };
        self.waiting = next.clone();
        Ok(Step { notes, next })
    }

    fn wrong(&self, got: &str) -> WrongInput {
        WrongInput {
            plan: self.plan_id.clone(),
            waiting: self.waiting.name().to_string(),
            got: got.to_string(),
        }
    }

    /// The world of a new step: its candidates; the look-ahead first, once.
    fn on_state(&mut self, state: WorldState) -> Request {
        if let Some((text, held)) = self.failed.take() {
            if vocab::Task::parse(&text).is_some_and(|t| t.done_in(held.as_deref(), &state)) {
                self.history.push(text);
            }
        }
        self.held = state.held.clone();
        self.candidates = prompt::candidates(&self.skills, &state, false);
        self.scene = prompt::scene_of(&state);
        match &self.cfg.lookahead {
            Some(la) if !self.looked_ahead => {
                self.looked_ahead = true;
                // The look-ahead also asks about objects the table lacks.
                Request::LookAhead(Box::new(LookAheadJob {
                    skills: self.skills.clone(),
                    state,
                    absent: la.refuse_absent < 1.0,
                    config: la.clone(),
                    answers: self.answers.clone(),
                }))
            }
            _ => self.ask_affordances(),
        }
    }

    /// The plan waits for the user to say which of the question's options is meant.
    fn ask_user(&mut self, q: Question, job: LookAheadJob, notes: &mut Vec<Note>) -> Request {
        let state = PlanState::Asking {
            question: q.text(),
            options: q.options.clone(),
        };
        notes.push(Note::Status(self.status(state)));
        notes.push(Note::Event(PlanEventKind::Question {
            step: q.step,
            history: q.history.clone(),
            question: q.text(),
            options: q.options.clone(),
        }));
        self.asked = Some(job);
        Request::AwaitAnswer(q)
    }

    /// An answer pins its step and the look-ahead runs again with it (it may ask about
    /// a later step); none of the options refuses the plan. An option the question does
    /// not have changes nothing and is an error.
    fn on_answer(
        &mut self,
        choice: Option<usize>,
        q: Question,
        notes: &mut Vec<Note>,
    ) -> Result<Request, WrongInput> {
        let Some(i) = choice else {
            notes.push(Note::Event(PlanEventKind::Answered { option: None }));
            let reason = format!("refused: no option was chosen for \"{}\"", q.text());
            let cmd = self.plan.handle(select::Event::Refuse(reason));
            return Ok(self.follow(cmd, notes));
        };
        let Some(text) = q.options.get(i) else {
            return Err(self.wrong("an answer out of range"));
        };
        let Some(mut job) = self.asked.take() else {
            return Err(self.wrong("an answer to no question"));
        };
        notes.push(Note::Event(PlanEventKind::Answered {
            option: Some(text.clone()),
        }));
        notes.push(Note::Status(self.status(PlanState::Planning)));
        self.answers.push(Answer {
            step: q.step,
            text: text.clone(),
        });
        job.answers = self.answers.clone();
        Ok(Request::LookAhead(Box::new(job)))
    }

    /// Each skill is asked about the candidates it would run ("done" is always 1).
    fn ask_affordances(&mut self) -> Request {
        self.affordance = vec![1.0; self.candidates.len()];
        if !self.cfg.affordances {
            return self.ask_scores();
        }
        let asks: Vec<AffordanceAsk> = self
            .skills
            .iter()
            .filter_map(|s| {
                let texts: Vec<String> = self
                    .candidates
                    .iter()
                    .filter(|c| c.skill == s.name)
                    .map(|c| c.text.clone())
                    .collect();
                (!texts.is_empty()).then(|| AffordanceAsk {
                    skill: s.name.clone(),
                    texts,
                })
            })
            .collect();
        Request::Affordances(asks)
    }

    fn scatter(
        &mut self,
        asks: &[AffordanceAsk],
        values: Vec<Vec<f64>>,
    ) -> Result<(), AffordanceMismatch> {
        if values.len() != asks.len() {
            return Err(AffordanceMismatch::Skills {
                answers: values.len(),
                skills: asks.len(),
            });
        }
        for (ask, vals) in asks.iter().zip(values) {
            if vals.len() != ask.texts.len() {
                return Err(AffordanceMismatch::Candidates {
                    skill: ask.skill.clone(),
                    answers: vals.len(),
                    candidates: ask.texts.len(),
                });
            }
            let idx = (0..self.candidates.len()).filter(|&i| self.candidates[i].skill == ask.skill);
            for (i, v) in idx.zip(vals) {
                self.affordance[i] = v;
            }
        }
        Ok(())
    }

    fn ask_scores(&self) -> Request {
        Request::Score {
            scene: self.scene.clone(),
            history: self.history.clone(),
            texts: self.candidates.iter().map(|c| c.text.clone()).collect(),
        }
    }

    /// The step's table: p_LLM × affordance; the selection chooses.
    fn on_scores(&mut self, lp: &[CandidateLp], notes: &mut Vec<Note>) -> Request {
        if lp.len() != self.candidates.len() {
            let reason = format!(
                "the language model scored {} of {} candidates",
                lp.len(),
                self.candidates.len()
            );
            return self.end(PlanState::Failed { reason }, notes);
        }
        let texts: Vec<String> = self.candidates.iter().map(|c| c.text.clone()).collect();
        let mut inputs = candidate_inputs(texts, lp, &self.affordance);
        // Once the look-ahead has let a plan go ahead, "done" is no step until one has
        // succeeded (after a failed first pick the model sees the same prompt as before
        // it, and ending there would achieve nothing).
        let done_ruled_out = self.cfg.lookahead.is_some() && self.history.is_empty();
        if done_ruled_out {
            rule_out_done(&mut inputs);
        }
        rule_out_moved(&mut inputs, &self.history);
        self.scored_after = (self.history.clone(), done_ruled_out);
        // A step the user chose is taken when the plan reaches it.
        let answered = self.answers.iter().find(|a| a.step == self.history.len());
        self.plan.prefer(answered.map(|a| a.text.clone()));
        self.last = std::mem::take(&mut self.candidates);
        let table: Vec<ScoredCandidate> = score_table(&inputs, self.cfg.select.normalise);
        let cmd = self.plan.handle(select::Event::Scored(table));
        self.follow(cmd, notes)
    }

    /// Carries out the selection's command.
    fn follow(
        &mut self,
        cmd: Result<select::Command, select::WrongState>,
        notes: &mut Vec<Note>,
    ) -> Request {
        let cmd = match cmd {
            Ok(c) => c,
            Err(e) => {
                return self.end(
                    PlanState::Failed {
                        reason: e.to_string(),
                    },
                    notes,
                )
            }
        };
        match cmd {
            select::Command::Score => Request::ReadState,
            select::Command::Start { index, text } => {
                notes.push(Note::Status(
                    self.status(PlanState::Executing { step: index }),
                ));
                self.note_chosen(index, notes);
                let Some(skill) = self.last.iter().find(|c| c.text == text) else {
                    let reason = format!("no skill runs `{text}`");
                    return self.end(PlanState::Failed { reason }, notes);
                };
                let goal_id = vocab::goal_id(&self.plan_id, index);
                let order = GoalOrder {
                    index,
                    skill: skill.skill.clone(),
                    goal_id: goal_id.clone(),
                    text,
                };
                self.plan.set_goal(index, &goal_id);
                Request::StartGoal(order)
            }
            select::Command::Finish(state) => {
                let last = self.plan.steps().len().saturating_sub(1);
                if self.plan.steps().last().is_some_and(|s| s.text == DONE) {
                    self.note_chosen(last, notes);
                }
                if state == PlanState::Succeeded && !self.success.is_empty() {
                    Request::FinalWorld
                } else {
                    self.end(state, notes)
                }
            }
        }
    }

    fn note_chosen(&self, index: usize, notes: &mut Vec<Note>) {
        if let Some(step) = self.plan.steps().get(index) {
            notes.push(Note::Event(PlanEventKind::StepChosen {
                step: step.clone(),
                history: self.scored_after.0.clone(),
                scene: self.scene.clone(),
                done_ruled_out: self.scored_after.1,
            }));
        }
    }

    /// The end: the status first (a client that sees the event then asks for the status
    /// must find the end), then the event.
    fn end(&mut self, state: PlanState, notes: &mut Vec<Note>) -> Request {
        let s = self.status(state.clone());
        notes.push(Note::Status(s.clone()));
        notes.push(Note::Event(PlanEventKind::PlanDone { state }));
        Request::Finished(s)
    }
}

#[cfg(test)]
mod tests;
