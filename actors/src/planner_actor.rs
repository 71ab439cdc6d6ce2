//! The planner actor: takes instructions on `planner/instruct`, runs their plans one at
//! a time (there is one robot), answers `planner/plans/<plan>` (and `planner/plans/*`)
//! and `planner/cancel`, and publishes every event, with each step's full score table,
//! on `planner/events`.
//!
//! Every decision is the pure crate's: a plan's closed loop is
//! `sayzen_planner::plan_loop::PlanLoop` (look-ahead, scoring, selection, retries,
//! refusals, cancel, the success check) and the plans it knows are a
//! `sayzen_planner::book::PlanBook`. This module performs what they ask (bus queries,
//! the language model on the blocking pool, skill goals) and passes on what they say.

use std::sync::{Arc, Mutex};

use anyhow::{anyhow, Result};
use sayzen_planner::book::{PlanBook, KEEP_PLANS};
use sayzen_planner::llm::{CandidateLp, LlmError, StepScorer};
use sayzen_planner::lookahead::Question;
use sayzen_planner::plan_loop::{
    AffordanceAsk, GoalOrder, Input, Note, PlanConfig, PlanLoop, Request,
};
use sayzen_schemas::vocab::{Predicate, PLANNER};
use sayzen_schemas::{
    encode, AffordanceReply, AffordanceRequest, CancelRequest, Header, Keys, Outcome, PlanEvent,
    PlanEventKind, PlanState, PlanStatus, SkillSpec, Stamper, WorldState,
};
use tokio::sync::{watch, Notify};
use zenoh::Session;

use crate::bus::{self, now_ns, Counters, ASK};
use crate::goal_client::{start_goal, GoalLost, RunningGoal};
use crate::plan_log::PlanLog;

mod queries;
use queries::{on_answer, on_cancel, on_instruct, on_plans};

/// How a planner plans, and where it keeps its plans.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PlannerConfig {
    /// How each plan is planned.
    pub plan: PlanConfig,
    /// Where plans are kept across restarts (`None`: in memory only).
    pub state: Option<std::path::PathBuf>,
}

/// Where a running plan's answers come from.
pub type AnswerRx = tokio::sync::mpsc::UnboundedReceiver<Option<usize>>;

/// The language model, shared with the blocking pool.
pub type SharedScorer = Arc<Mutex<StepScorer>>;

/// Runs `f` on the language model, on the blocking pool.
async fn with_scorer<T: Send + 'static>(
    scorer: &SharedScorer,
    f: impl FnOnce(&mut StepScorer) -> std::result::Result<T, LlmError> + Send + 'static,
) -> Result<T> {
    let scorer = Arc::clone(scorer);
    tokio::task::spawn_blocking(move || {
        let mut s = scorer
            .lock()
            .map_err(|_| anyhow!("the language model lock is poisoned"))?;
        f(&mut s).map_err(anyhow::Error::from)
    })
    .await?
}

/// One plan's inputs.
pub struct PlanRequest<'a> {
    /// The plan's id.
    pub plan_id: &'a str,
    /// The instruction.
    pub instruction: &'a str,
    /// Success predicates checked when it ends with "done".
    pub success: &'a [Predicate],
    /// Turns true when a user cancels it.
    pub cancel: watch::Receiver<bool>,
    /// Answers to the plan's questions (the option, 0-based, or `None` for none of
    /// them); `None`: nobody can answer, and a question refuses the plan.
    pub answers: Option<AnswerRx>,
    /// Numbers the events on `planner/events`.
    pub stamper: &'a mut Stamper,
}

/// What a running plan reaches on the bus.
struct Io<'a> {
    session: &'a Session,
    keys: &'a Keys,
    scorer: &'a SharedScorer,
    plan_id: &'a str,
    instruction: &'a str,
    cancel: watch::Receiver<bool>,
    answers: Option<AnswerRx>,
    running: Option<RunningGoal>,
}

/// Runs one plan to its end. `on_update` sees the plan's status after every change and
/// `on_event` every event (each is also published on `planner/events`).
pub async fn run_plan(
    session: &Session,
    keys: &Keys,
    scorer: &SharedScorer,
    cfg: &PlanConfig,
    req: PlanRequest<'_>,
    on_update: &mut (dyn FnMut(&PlanStatus) + Send),
    on_event: &mut (dyn FnMut(&PlanEvent) + Send),
) -> Result<PlanStatus> {
    let events = bus::publisher(session, keys.planner_events()).await?;
    let (mut plan, mut next) = PlanLoop::new(
        req.plan_id,
        req.instruction,
        req.success.to_vec(),
        cfg.clone(),
    );
    let stamper = req.stamper;
    let mut io = Io {
        session,
        keys,
        scorer,
        plan_id: req.plan_id,
        instruction: req.instruction,
        cancel: req.cancel,
        answers: req.answers,
        running: None,
    };
    loop {
        if let Request::Finished(status) = next {
            return Ok(status);
        }
        let (what, t0) = (next.name(), std::time::Instant::now());
        tracing::debug!("plan {}: waiting for {what}", req.plan_id);
        let input = io.perform(next).await;
        tracing::debug!(
            "plan {}: {what} after {:.0} ms",
            req.plan_id,
            t0.elapsed().as_secs_f64() * 1e3
        );
        let step = plan.handle(input)?;
        for note in step.notes {
            match note {
                Note::Status(s) => on_update(&s),
                Note::Event(kind) => {
                    if let PlanEventKind::PlanDone { state } = &kind {
                        tracing::info!("plan {}: {state}", req.plan_id);
                    }
                    let ev = PlanEvent {
                        header: stamper.next(0, now_ns()).with_plan(req.plan_id),
                        plan_id: req.plan_id.to_string(),
                        kind,
                    };
                    on_event(&ev);
                    let _ = events.put(encode(&ev)).await;
                }
            }
        }
        next = step.next;
    }
}

impl Io<'_> {
    /// Carries out one request; what came of it (a failure, or a user's cancel, too).
    async fn perform(&mut self, req: Request) -> Input {
        let cancellable = !matches!(
            req,
            Request::StartGoal(_)
                | Request::AwaitGoal(_)
                | Request::CancelGoal(_)
                | Request::FinalWorld
                | Request::Finished(_)
        );
        if cancellable && *self.cancel.borrow() {
            return Input::Cancel;
        }
        let r = match req {
            Request::Describe(names) => self.describe(&names).await.map(Input::Described),
            Request::ReadState => self.state().await.map(Input::State),
            Request::LookAhead(job) => {
                let instruction = self.instruction.to_string();
                let ahead = with_scorer(self.scorer, move |s| {
                    let scene = job.scene();
                    job.run(|h, t| s.step(&scene, &instruction, h, t))
                })
                .await;
                if let Ok(a) = &ahead {
                    let steps: Vec<&str> = a.steps.iter().map(|s| s.text.as_str()).collect();
                    let verdict = a.refusal.as_deref().unwrap_or("go ahead");
                    tracing::info!("plan {}: look-ahead {steps:?}: {verdict}", self.plan_id);
                }
                ahead.map(Input::LookedAhead)
            }
            Request::Affordances(asks) => self.affordances(&asks).await.map(Input::Affordances),
            Request::Score {
                scene,
                history,
                texts,
            } => self.scores(scene, history, texts).await.map(Input::Scores),
            Request::StartGoal(g) => return self.start(&g).await,
            Request::AwaitGoal(g) => return self.wait(&g).await,
            Request::CancelGoal(g) => return self.cancel_goal(&g).await,
            Request::AwaitAnswer(q) => return self.await_answer(&q).await,
            Request::FinalWorld => self.state().await.map(Input::FinalState),
            Request::Finished(_) => return Input::Failed("the plan has ended".into()),
        };
        r.unwrap_or_else(|e| Input::Failed(format!("{e:#}")))
    }

    /// Waits for the answer to `q` (or a cancel); with nobody to answer, none of the
    /// options.
    async fn await_answer(&mut self, q: &Question) -> Input {
        tracing::info!("plan {}: asks {}", self.plan_id, q.text());
        let Some(rx) = self.answers.as_mut() else {
            return Input::Answer(None);
        };
        let mut cancel = self.cancel.clone();
        tokio::select! {
            a = rx.recv() => Input::Answer(a.flatten()),
            _ = async { let _ = cancel.wait_for(|c| *c).await; } => Input::Cancel,
        }
    }

    async fn describe(&self, names: &[String]) -> Result<Vec<SkillSpec>> {
        let mut specs = Vec::new();
        for s in names {
            specs.push(bus::get(self.session, &self.keys.skill_describe(s), ASK).await?);
        }
        Ok(specs)
    }

    async fn state(&self) -> Result<WorldState> {
        bus::get(self.session, &self.keys.sim_state(), ASK).await
    }

    async fn affordances(&self, asks: &[AffordanceAsk]) -> Result<Vec<Vec<f64>>> {
        let mut out = Vec::new();
        for ask in asks {
            let req = AffordanceRequest {
                header: Header::new(PLANNER),
                candidates: ask.texts.clone(),
            };
            let key = self.keys.skill_affordance(&ask.skill);
            let reply: AffordanceReply = bus::request(self.session, &key, &req, ASK).await?;
            out.push(reply.values);
        }
        Ok(out)
    }

    async fn scores(
        &self,
        scene: Vec<String>,
        history: Vec<String>,
        texts: Vec<String>,
    ) -> Result<Vec<CandidateLp>> {
        let instruction = self.instruction.to_string();
        with_scorer(self.scorer, move |s| {
            s.step(&scene, &instruction, &history, &texts)
        })
        .await
    }

    /// Sends the goal; a cancel while it is being sent is the machine's to decide.
    async fn start(&mut self, g: &GoalOrder) -> Input {
        let mut cancel = self.cancel.clone();
        let started = tokio::select! {
            r = start_goal(self.session, self.keys, &g.skill, self.plan_id, g.index, &g.text) => r,
            _ = async { let _ = cancel.wait_for(|c| *c).await; } => return Input::Cancel,
        };
        match started {
            Ok(running) => {
                let instance = running.instance.clone();
                self.running = Some(running);
                Input::GoalStarted { instance }
            }
            Err(e) => goal_failed(g, e),
        }
    }

    async fn wait(&mut self, g: &GoalOrder) -> Input {
        let Some(running) = self.running.take() else {
            return Input::Failed(format!("goal {} was not started", g.goal_id));
        };
        let mut cancel = self.cancel.clone();
        tokio::select! {
            r = running.wait(self.session, self.keys) => match r {
                Ok(r) => Input::GoalEnded { outcome: r.outcome, reason: None },
                Err(e) => goal_failed(g, e),
            },
            _ = async { let _ = cancel.wait_for(|c| *c).await; } => Input::Cancel,
        }
    }

    async fn cancel_goal(&mut self, g: &GoalOrder) -> Input {
        self.running = None;
        let cancel = CancelRequest {
            header: Header::new(PLANNER),
            id: g.goal_id.clone(),
        };
        let key = self.keys.skill_cancel(&g.skill);
        if let Err(e) = bus::request::<_, CancelRequest>(self.session, &key, &cancel, ASK).await {
            tracing::warn!("cancel goal {}: {e}", g.goal_id);
        }
        Input::GoalEnded {
            outcome: Outcome::Cancelled,
            reason: None,
        }
    }
}

/// A goal that ended without its skill's result: without a sim there is nothing to
/// retry on (the plan fails); anything else is a failed step.
fn goal_failed(g: &GoalOrder, e: anyhow::Error) -> Input {
    if matches!(e.downcast_ref::<GoalLost>(), Some(GoalLost::Sim { .. })) {
        return Input::Failed(format!("{e:#}"));
    }
    tracing::warn!("step {} `{}`: {e:#}", g.index, g.text);
    Input::GoalEnded {
        outcome: Outcome::Failed,
        reason: Some(format!("{e:#}")),
    }
}

/// The planner's book and the log it is kept in.
struct Shelf {
    book: PlanBook,
    log: Option<PlanLog>,
    /// Stops the running plan.
    running: Option<watch::Sender<bool>>,
    /// Passes answers to the running plan's questions.
    answer: Option<tokio::sync::mpsc::UnboundedSender<Option<usize>>>,
}

impl Shelf {
    /// Keeps `s` in the book and the log.
    fn put(&mut self, s: PlanStatus) {
        if let Some(log) = self.log.as_mut() {
            log.append(&s);
        }
        self.book.remember(s);
    }
}

type SharedShelf = Arc<Mutex<Shelf>>;

/// Opens the book: plans kept in `cfg.state` come back.
fn open_shelf(cfg: &PlannerConfig, stem: &str) -> Result<Shelf> {
    let mut book = PlanBook::new(stem);
    let mut log = None;
    if let Some(path) = &cfg.state {
        let (l, old) = PlanLog::open(path, KEEP_PLANS)?;
        tracing::info!("{} plans kept in {}", old.len(), path.display());
        for s in old {
            book.remember(s);
        }
        log = Some(l);
    }
    Ok(Shelf {
        book,
        log,
        running: None,
        answer: None,
    })
}

/// Runs the planner actor on `session` until `shutdown` turns true.
pub async fn serve(
    session: Session,
    keys: Keys,
    scorer: SharedScorer,
    cfg: PlannerConfig,
    mut shutdown: watch::Receiver<bool>,
    ready: Option<tokio::sync::oneshot::Sender<()>>,
) -> Result<()> {
    let zid = session.zid().to_string();
    let _token = bus::alive_token(&session, &keys, PLANNER).await?;
    let instruct_q = bus::queryable(&session, keys.planner_instruct()).await?;
    let plans_q = bus::queryable(&session, keys.planner_plan("**")).await?;
    let cancel_q = bus::queryable(&session, keys.planner_cancel()).await?;
    let answer_q = bus::queryable(&session, keys.planner_answer()).await?;
    let status_q = bus::queryable(&session, keys.actor_status(PLANNER)).await?;
    // Plan ids are unique across restarts of this planner: the session id, then a count.
    let stem: String = zid.chars().take(6).collect();
    let shelf = Arc::new(Mutex::new(open_shelf(&cfg, &stem)?));
    let products = cfg.plan.scoring.kernel.clone();
    let wake = Arc::new(Notify::new());
    let runner = tokio::spawn(run_queue(
        session.clone(),
        keys.clone(),
        scorer,
        cfg.plan,
        Arc::clone(&shelf),
        Arc::clone(&wake),
        shutdown.clone(),
    ));
    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    tracing::info!("planner ready ({products} products)");
    let mut counters = Counters::new(PLANNER);
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            Ok(q) = instruct_q.recv_async() => on_instruct(&q, &shelf, &wake, &mut counters).await,
            Ok(q) = plans_q.recv_async() => on_plans(&q, &keys, &shelf, &mut counters).await,
            Ok(q) = cancel_q.recv_async() => on_cancel(&q, &shelf, &mut counters).await,
            Ok(q) = answer_q.recv_async() => on_answer(&q, &shelf, &mut counters).await,
            Ok(q) = status_q.recv_async() => bus::reply(&q, &counters.status()).await,
        }
    }
    let _ = runner.await;
    Ok(())
}

/// The runner: one plan at a time, in order, until shutdown.
async fn run_queue(
    session: Session,
    keys: Keys,
    scorer: SharedScorer,
    cfg: PlanConfig,
    shelf: SharedShelf,
    wake: Arc<Notify>,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut stamper = Stamper::new(PLANNER);
    loop {
        // A shutdown seen while a plan ran is not seen again by `changed()`.
        if *shutdown.borrow() {
            break;
        }
        let next = shelf.lock().ok().and_then(|mut s| {
            let q = s.book.start_next()?;
            let (tx, rx) = watch::channel(false);
            s.running = Some(tx);
            let (atx, arx) = tokio::sync::mpsc::unbounded_channel();
            s.answer = Some(atx);
            Some((q, rx, arx))
        });
        let Some((q, cancel, answers)) = next else {
            tokio::select! {
                _ = wake.notified() => continue,
                _ = shutdown.changed() => break,
            }
        };
        let mut update = |s: &PlanStatus| {
            if let Ok(mut sh) = shelf.lock() {
                sh.put(s.clone());
            }
        };
        let req = PlanRequest {
            plan_id: &q.plan_id,
            instruction: &q.instruction,
            success: &q.success,
            cancel,
            answers: Some(answers),
            stamper: &mut stamper,
        };
        let mut quiet = |_: &PlanEvent| {};
        let r = tokio::select! {
            r = run_plan(&session, &keys, &scorer, &cfg, req, &mut update, &mut quiet) => r,
            _ = shutdown.changed() => Err(anyhow!("the planner stopped")),
        };
        if let Err(e) = r {
            fail_plan(
                &session,
                &keys,
                &shelf,
                &mut stamper,
                &q.plan_id,
                &format!("{e:#}"),
            )
            .await;
        }
        if let Ok(mut s) = shelf.lock() {
            s.book.finished();
            s.running = None;
            s.answer = None;
        }
    }
}

/// A plan the runner could not finish: failed in the book, and said so on the bus.
async fn fail_plan(
    session: &Session,
    keys: &Keys,
    shelf: &SharedShelf,
    stamper: &mut Stamper,
    plan_id: &str,
    reason: &str,
) {
    tracing::warn!("plan {plan_id}: {reason}");
    if let Ok(mut s) = shelf.lock() {
        if let Some(status) = s.book.fail(plan_id, reason) {
            s.put(status);
        }
    }
    let failed = PlanEvent {
        header: stamper.next(0, now_ns()).with_plan(plan_id),
        plan_id: plan_id.to_string(),
        kind: PlanEventKind::PlanDone {
            state: PlanState::Failed {
                reason: reason.to_string(),
            },
        },
    };
    let _ = bus::put(session, &keys.planner_events(), &failed).await;
}
