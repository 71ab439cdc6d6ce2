//! The plan book: every plan a planner knows (for `planner/plans/<plan>`), the queue of
//! plans waiting for the one robot, which plan runs, plan ids, how many plans are kept
//! and which are forgotten, what a cancel does. Pure: the planner actor keeps it behind
//! a lock, writes what it says to keep into the plan log, and signals the running plan.

use std::collections::{BTreeMap, VecDeque};

use sayzen_schemas::vocab::Predicate;
use sayzen_schemas::{Header, PlanState, PlanStatus};

/// Most plans kept for `status` (the oldest ended ones are forgotten first).
pub const KEEP_PLANS: usize = 1000;

/// Most plans waiting to run.
pub const MAX_QUEUED: usize = 64;

/// A plan waiting to run.
#[derive(Clone, Debug, PartialEq)]
pub struct Queued {
    /// Its id.
    pub plan_id: String,
    /// The instruction, trimmed.
    pub instruction: String,
    /// Its success predicates.
    pub success: Vec<Predicate>,
}

/// Why the book refused a request, in words, with the code its error reply carries.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BookError {
    /// The queue holds its most.
    #[error("{0} plans are already waiting")]
    QueueFull(usize),
    /// No plan of that id is known.
    #[error("no plan `{0}`")]
    Unknown(String),
    /// The plan has ended (its state in words).
    #[error("plan `{plan}` has already ended ({state})")]
    Ended {
        /// The plan.
        plan: String,
        /// Its state.
        state: String,
    },
    /// An answer to a plan that is not asking.
    #[error("plan {plan} is {state}, not asking")]
    NotAsking {
        /// The plan.
        plan: String,
        /// Its state.
        state: String,
    },
    /// An answer its question has no option for.
    #[error("option {option}: the question has 1–{options}")]
    NoSuchOption {
        /// The option asked for.
        option: usize,
        /// How many the question has.
        options: usize,
    },
}

impl BookError {
    /// The code of the error reply (`sayzen.Error`'s `code`).
    pub fn code(&self) -> &'static str {
        match self {
            BookError::QueueFull(_) => "busy",
            BookError::Unknown(_) | BookError::Ended { .. } => "unknown_plan",
            BookError::NotAsking { .. } => "not_asking",
            BookError::NoSuchOption { .. } => "bad_answer",
        }
    }
}

/// What a cancel did.
#[derive(Clone, Debug, PartialEq)]
pub enum Cancelled {
    /// The plan is running: the runner must stop it (it ends as cancelled).
    Running,
    /// The plan was waiting: it is out of the queue, cancelled (keep this status).
    Dequeued(Box<PlanStatus>),
}

/// Whether a plan's state is an end.
pub fn has_ended(state: &PlanState) -> bool {
    matches!(
        state,
        PlanState::Succeeded | PlanState::Failed { .. } | PlanState::Cancelled
    )
}

/// Every plan's status, the queue, the running plan.
#[derive(Clone, Debug)]
pub struct PlanBook {
    stem: String,
    plans: BTreeMap<String, PlanStatus>,
    order: VecDeque<String>,
    queue: VecDeque<Queued>,
    running: Option<String>,
    next: u64,
    keep: usize,
    max_queued: usize,
}

impl PlanBook {
    /// An empty book whose plan ids are `p<stem>-<n>` (the stem keeps them unique across
    /// restarts: the planner's session id).
    pub fn new(stem: &str) -> PlanBook {
        PlanBook::with_limits(stem, KEEP_PLANS, MAX_QUEUED)
    }

    /// [`PlanBook::new`] keeping at most `keep` plans with at most `max_queued` waiting.
    pub fn with_limits(stem: &str, keep: usize, max_queued: usize) -> PlanBook {
        PlanBook {
            stem: stem.to_string(),
            plans: BTreeMap::new(),
            order: VecDeque::new(),
            queue: VecDeque::new(),
            running: None,
            next: 0,
            keep: keep.max(1),
            max_queued,
        }
    }

    /// Keeps `s` (new, or the plan's latest status); forgets the oldest ended plans
    /// beyond the limit.
    pub fn remember(&mut self, s: PlanStatus) {
        if !self.plans.contains_key(&s.plan_id) {
            self.order.push_back(s.plan_id.clone());
        }
        self.plans.insert(s.plan_id.clone(), s);
        while self.order.len() > self.keep {
            let ended = self
                .order
                .iter()
                .position(|id| self.plans.get(id).is_some_and(|p| has_ended(&p.state)));
            let Some(i) = ended else { break };
            if let Some(id) = self.order.remove(i) {
                self.plans.remove(&id);
            }
        }
    }

    /// Takes an instruction (checked) into the queue; returns its accepted status, or
    /// why not (the queue is full).
    pub fn accept(
        &mut self,
        instruction: &str,
        success: Vec<Predicate>,
    ) -> Result<PlanStatus, BookError> {
        if self.queue.len() >= self.max_queued {
            return Err(BookError::QueueFull(self.max_queued));
        }
        self.next += 1;
        let plan_id = format!("p{}-{}", self.stem, self.next);
        let status = PlanStatus {
            header: Header::new("planner"),
            plan_id: plan_id.clone(),
            instruction: instruction.to_string(),
            state: PlanState::Accepted,
            steps: Vec::new(),
        };
        self.remember(status.clone());
        self.queue.push_back(Queued {
            plan_id,
            instruction: instruction.to_string(),
            success,
        });
        Ok(status)
    }

    /// The next plan to run, now running; `None` when none waits.
    pub fn start_next(&mut self) -> Option<Queued> {
        let q = self.queue.pop_front()?;
        self.running = Some(q.plan_id.clone());
        Some(q)
    }

    /// The running plan has ended.
    pub fn finished(&mut self) {
        self.running = None;
    }

    /// The plan that runs, if any.
    pub fn running(&self) -> Option<&str> {
        self.running.as_deref()
    }

    /// Marks a plan failed (the runner could not finish it); returns its status to keep.
    pub fn fail(&mut self, plan_id: &str, reason: &str) -> Option<PlanStatus> {
        let mut s = self.plans.get(plan_id)?.clone();
        if has_ended(&s.state) {
            return None;
        }
        s.state = PlanState::Failed {
            reason: reason.to_string(),
        };
        self.remember(s.clone());
        Some(s)
    }

    /// The option (0-based; `None`: none of them) that answer `option` (counted from 1;
    /// `None`: none of them) picks of plan `plan_id`'s question: an unknown plan, one
    /// that is not asking, or an option its question lacks is refused, with the reason's
    /// code (`unknown_plan`, `not_asking`, `bad_answer`) and words.
    pub fn answer(&self, plan_id: &str, option: Option<usize>) -> Result<Option<usize>, BookError> {
        let status = self
            .get(plan_id)
            .ok_or_else(|| BookError::Unknown(plan_id.to_string()))?;
        let PlanState::Asking { options, .. } = &status.state else {
            return Err(BookError::NotAsking {
                plan: plan_id.to_string(),
                state: status.state.to_string(),
            });
        };
        match option {
            None => Ok(None),
            Some(k) if (1..=options.len()).contains(&k) => Ok(Some(k - 1)),
            Some(k) => Err(BookError::NoSuchOption {
                option: k,
                options: options.len(),
            }),
        }
    }

    /// Cancels a running or waiting plan; an ended or unknown one is an error in words.
    pub fn cancel(&mut self, plan_id: &str) -> Result<Cancelled, BookError> {
        if self.running.as_deref() == Some(plan_id) {
            return Ok(Cancelled::Running);
        }
        if let Some(i) = self.queue.iter().position(|q| q.plan_id == plan_id) {
            self.queue.remove(i);
            let mut s = self
                .plans
                .get(plan_id)
                .cloned()
                .ok_or_else(|| BookError::Unknown(plan_id.to_string()))?;
            s.state = PlanState::Cancelled;
            self.remember(s.clone());
            return Ok(Cancelled::Dequeued(Box::new(s)));
        }
        match self.plans.get(plan_id) {
            Some(p) => Err(BookError::Ended {
                plan: plan_id.to_string(),
                state: p.state.to_string(),
            }),
            None => Err(BookError::Unknown(plan_id.to_string())),
        }
    }

    /// One plan's status.
    pub fn get(&self, plan_id: &str) -> Option<&PlanStatus> {
        self.plans.get(plan_id)
    }

    /// Every plan's status, oldest first.
    pub fn all(&self) -> Vec<PlanStatus> {
        self.order
            .iter()
            .filter_map(|id| self.plans.get(id).cloned())
            .collect()
    }

    /// How many plans wait.
    pub fn queued(&self) -> usize {
        self.queue.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_queue_in_order_and_run_one_at_a_time() {
        let mut b = PlanBook::new("abc");
        let a = b.accept("pick up the red block", Vec::new()).unwrap();
        let c = b.accept("pick up the blue block", Vec::new()).unwrap();
        assert_eq!(
            (a.plan_id.as_str(), c.plan_id.as_str()),
            ("pabc-1", "pabc-2")
        );
        assert_eq!(b.queued(), 2);
        let first = b.start_next().unwrap();
        assert_eq!(first.plan_id, "pabc-1");
        assert_eq!(b.running(), Some("pabc-1"));
        b.finished();
        assert_eq!(b.start_next().unwrap().plan_id, "pabc-2");
        assert!(b.start_next().is_none());
        let ids: Vec<String> = b.all().into_iter().map(|s| s.plan_id).collect();
        assert_eq!(ids, ["pabc-1", "pabc-2"]);
    }

    #[test]
    fn a_full_queue_refuses_and_changes_nothing() {
        let mut b = PlanBook::with_limits("x", 10, 2);
        b.accept("a", Vec::new()).unwrap();
        b.accept("b", Vec::new()).unwrap();
        let e = b.accept("c", Vec::new()).unwrap_err();
        assert_eq!(e.to_string(), "2 plans are already waiting");
        assert_eq!(b.queued(), 2);
        assert_eq!(b.all().len(), 2);
    }

    #[test]
    fn cancel_stops_the_running_dequeues_the_waiting_and_refuses_the_rest() {
        let mut b = PlanBook::new("x");
        b.accept("a", Vec::new()).unwrap();
        b.accept("b", Vec::new()).unwrap();
        b.start_next();
        assert_eq!(b.cancel("px-1"), Ok(Cancelled::Running));
        match b.cancel("px-2").unwrap() {
            Cancelled::Dequeued(s) => assert_eq!(s.state, PlanState::Cancelled),
            other => panic!("{other:?}"),
        }
        assert_eq!(b.queued(), 0);
        assert_eq!(b.get("px-2").unwrap().state, PlanState::Cancelled);
        let e = b.cancel("px-2").unwrap_err();
        assert_eq!(e.to_string(), "plan `px-2` has already ended (cancelled)");
        assert_eq!(b.cancel("nope").unwrap_err().to_string(), "no plan `nope`");
        assert_eq!(e.code(), "unknown_plan");
    }

    #[test]
    fn the_oldest_ended_plans_are_forgotten_first() {
        let mut b = PlanBook::with_limits("x", 2, 10);
        let mut first = b.accept("a", Vec::new()).unwrap();
        b.accept("b", Vec::new()).unwrap();
        // Nothing has ended: a third plan is kept beyond the limit.
        b.accept("c", Vec::new()).unwrap();
        assert_eq!(b.all().len(), 3);
        first.state = PlanState::Succeeded;
        b.remember(first);
        let ids: Vec<String> = b.all().into_iter().map(|s| s.plan_id).collect();
        assert_eq!(ids, ["px-2", "px-3"]);
    }

    #[test]
    fn a_plan_the_runner_could_not_finish_is_failed_once() {
        let mut b = PlanBook::new("x");
        b.accept("a", Vec::new()).unwrap();
        let s = b.fail("px-1", "the planner stopped").unwrap();
        assert_eq!(
            s.state,
            PlanState::Failed {
                reason: "the planner stopped".into()
            }
        );
        assert!(b.fail("px-1", "again").is_none());
        assert!(b.fail("nope", "x").is_none());
    }

    #[test]
    fn an_answer_needs_a_plan_that_asks_and_one_of_its_options() {
        let mut b = PlanBook::new("px");
        let id = b
            .accept("put the block in the bowl", Vec::new())
            .unwrap()
            .plan_id;
        assert_eq!(
            b.answer("nope", Some(1)).unwrap_err().code(),
            "unknown_plan"
        );
        assert_eq!(b.answer(&id, Some(1)).unwrap_err().code(), "not_asking");
        let mut s = b.get(&id).unwrap().clone();
        s.state = PlanState::Asking {
            question: "which do you mean: 1. a, 2. b?".into(),
            options: vec!["a".into(), "b".into()],
        };
        b.remember(s);
        assert_eq!(b.answer(&id, Some(2)), Ok(Some(1)));
        assert_eq!(b.answer(&id, None), Ok(None));
        assert_eq!(b.answer(&id, Some(3)).unwrap_err().code(), "bad_answer");
        assert_eq!(b.answer(&id, Some(0)).unwrap_err().code(), "bad_answer");
    }
}
