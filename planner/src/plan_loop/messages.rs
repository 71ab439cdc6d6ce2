//! What the plan loop asks for and what answers it: the messages between
//! [`super::PlanLoop`] and the actor that carries its requests out.

use sayzen_schemas::{Outcome, PlanEventKind, PlanStatus, SkillSpec, WorldState};

use super::LookAheadJob;
use crate::llm::CandidateLp;
use crate::lookahead::{Lookahead, Question};

/// One skill's affordance question: these texts, in this order.
#[derive(Clone, Debug, PartialEq)]
pub struct AffordanceAsk {
    /// The skill.
    pub skill: String,
    /// The candidate texts it would run.
    pub texts: Vec<String>,
}

/// A step to run as a skill goal.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalOrder {
    /// Index of the step in the plan.
    pub index: usize,
    /// The skill that runs it.
    pub skill: String,
    /// The goal id, `<plan>-<index>`.
    pub goal_id: String,
    /// The skill text.
    pub text: String,
}

/// What the actor is to do next.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// Ask these skills to describe themselves: [`Input::Described`].
    Describe(Vec<String>),
    /// Read the world: [`Input::State`].
    ReadState,
    /// Run the look-ahead with the language model: [`Input::LookedAhead`].
    LookAhead(Box<LookAheadJob>),
    /// Ask each skill its affordances: [`Input::Affordances`], one list per ask.
    Affordances(Vec<AffordanceAsk>),
    /// Score `texts` after `history` with the language model: [`Input::Scores`].
    Score {
        /// The table's objects ([`prompt::scene_of`]).
        scene: Vec<String>,
        /// The steps done so far.
        history: Vec<String>,
        /// The candidates.
        texts: Vec<String>,
    },
    /// Send the goal: [`Input::GoalStarted`] once a skill took it, else
    /// [`Input::GoalEnded`]; [`Input::Cancel`] if a user cancels meanwhile.
    StartGoal(GoalOrder),
    /// Wait for the started goal's result: [`Input::GoalEnded`], or [`Input::Cancel`].
    AwaitGoal(GoalOrder),
    /// Cancel the running goal, then [`Input::GoalEnded`] with [`Outcome::Cancelled`].
    CancelGoal(GoalOrder),
    /// Ask the user which option is meant (the plan's status says so, `asking`):
    /// [`Input::Answer`], or [`Input::Cancel`].
    AwaitAnswer(Question),
    /// Read the world for the success check: [`Input::FinalState`]. The last goal's
    /// skill held still until what it let go of had landed (`sayzen_skills::goal`), so
    /// there is nothing to wait for.
    FinalWorld,
    /// The plan has ended; nothing more to do.
    Finished(PlanStatus),
}

/// What came of a request, or a user's cancel.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// The skills' specs, in the order asked.
    Described(Vec<SkillSpec>),
    /// The world.
    State(WorldState),
    /// The look-ahead's plan and verdict.
    LookedAhead(Lookahead),
    /// Each ask's affordances, in order.
    Affordances(Vec<Vec<f64>>),
    /// The language model's scores of the texts, in order.
    Scores(Vec<CandidateLp>),
    /// A skill instance took the goal.
    GoalStarted {
        /// Its session id.
        instance: Option<String>,
    },
    /// The goal ended (or could not start).
    GoalEnded {
        /// How.
        outcome: Outcome,
        /// Why, when it did not end with a skill result.
        reason: Option<String>,
    },
    /// The world after the plan's end.
    FinalState(WorldState),
    /// The user's answer to the question: the index of the option meant, or `None`
    /// for none of them (the plan is refused).
    Answer(Option<usize>),
    /// A user cancelled the plan.
    Cancel,
    /// Something the plan cannot go on after (a bus error, the sim gone).
    Failed(String),
}

/// Something to pass on while the plan goes.
#[derive(Clone, Debug, PartialEq)]
pub enum Note {
    /// The plan's status changed: keep it for `planner/plans/<plan>`.
    Status(PlanStatus),
    /// Publish this on `planner/events`.
    Event(PlanEventKind),
}

/// The machine's answer to one input: notes to pass on, then the next request.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// In order.
    pub notes: Vec<Note>,
    /// What to do next.
    pub next: Request,
}

/// An input that does not answer what was asked (or comes after the end).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("plan {plan} was waiting for {waiting}, not {got}")]
pub struct WrongInput {
    /// The plan.
    pub plan: String,
    /// What it asked for.
    pub waiting: String,
    /// What came.
    pub got: String,
}

impl Request {
    /// What the machine waits for, in words.
    pub fn name(&self) -> &'static str {
        match self {
            Request::Describe(_) => "the skills' specs",
            Request::ReadState => "the world state",
            Request::LookAhead(_) => "the look-ahead",
            Request::Affordances(_) => "affordances",
            Request::Score { .. } => "language-model scores",
            Request::StartGoal(_) => "a goal to start",
            Request::AwaitGoal(_) => "a goal's result",
            Request::CancelGoal(_) => "a cancelled goal",
            Request::AwaitAnswer(_) => "an answer",
            Request::FinalWorld => "the final world state",
            Request::Finished(_) => "nothing (it has ended)",
        }
    }
}

pub(super) fn input_name(i: &Input) -> &'static str {
    match i {
        Input::Described(_) => "skill specs",
        Input::State(_) => "a world state",
        Input::LookedAhead(_) => "a look-ahead",
        Input::Affordances(_) => "affordances",
        Input::Scores(_) => "scores",
        Input::GoalStarted { .. } => "a started goal",
        Input::GoalEnded { .. } => "a goal's end",
        Input::FinalState(_) => "a final world state",
        Input::Answer(_) => "an answer",
        Input::Cancel => "a cancel",
        Input::Failed(_) => "a failure",
    }
}
