//! The planner actor: takes instructions on `planner/instruct`, runs their plans one at
//! a time (there is one robot), answers `planner/plans/<plan>` (and `planner/plans/*`)
//! and `planner/cancel`, and publishes every event, with each step's full score table,
//! on `planner/events`.
//!
//! A plan's closed loop: read `sim/state` and every skill's `describe`, build the
//! candidates, ask each skill's `affordance`, score the candidates with the language
//! model, let the SayCan state machine choose, send the goal and wait for its result.
//! Before the first step, the look-ahead plays the plan forward symbolically and may
//! refuse. When the plan ends with "done" and the instruction carried success
//! predicates, they are checked on the sim's state.
//!
//! The logic (candidates, prompt, scoring, look-ahead, selection) lives in
//! `sayzen-planner`; this module only receives, calls and publishes.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use sayzen_planner::llm::StepScorer;
use sayzen_planner::lookahead::{look_ahead_state, LookaheadConfig};
use sayzen_planner::prompt::{self, Candidate};
use sayzen_planner::select::{
    candidate_inputs, rule_out_done, score_table, Command, Event, Plan, SelectConfig, DONE,
};
use sayzen_schemas::{
    encode, AffordanceReply, AffordanceRequest, CancelRequest, Header, InstructReply, Instruction,
    Keys, Outcome, PlanEvent, PlanEventKind, PlanState, PlanStatus, ScoredCandidate, ScoringInfo,
    SkillSpec, Stamper, WorldState,
};
use sayzen_sim::predicates::Predicate;
use tokio::sync::{watch, Notify};
use zenoh::Session;

use crate::bus::{self, now_ns, Counters};
use crate::cli::{start_goal, GoalLost};
use crate::plan_log::PlanLog;

/// The skills a planner asks by default.
pub const SKILLS: [&str; 2] = ["pick", "place"];

/// How long a planner waits for one bus answer.
const ASK: Duration = Duration::from_secs(10);

/// Most plans kept for `status` (the oldest ended ones are forgotten first).
pub const KEEP_PLANS: usize = 1000;

/// Most plans waiting to run.
pub const MAX_QUEUED: usize = 64;

/// How a planner plans.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerConfig {
    /// SayCan selection.
    pub select: SelectConfig,
    /// The look-ahead before the first step (`None`: no look-ahead).
    pub lookahead: Option<LookaheadConfig>,
    /// Ask the skills' affordances (false: the language model alone, every affordance 1).
    pub affordances: bool,
    /// The model and settings, as `planner/events` reports them for `sayzen verify`.
    pub scoring: ScoringInfo,
    /// Where plans are kept across restarts (`None`: in memory only).
    pub state: Option<std::path::PathBuf>,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            select: SelectConfig::default(),
            lookahead: Some(LookaheadConfig::default()),
            affordances: true,
            scoring: ScoringInfo {
                normalise: "trie".into(),
                affordances: true,
                choose: "descend".into(),
                ..Default::default()
            },
            state: None,
        }
    }
}

/// The language model, shared with the blocking pool.
pub type SharedScorer = Arc<Mutex<StepScorer>>;

/// Runs `f` on the language model, on the blocking pool.
async fn with_scorer<T: Send + 'static>(
    scorer: &SharedScorer,
    f: impl FnOnce(&mut StepScorer) -> std::result::Result<T, sayzen_planner::llm::LlmError>
        + Send
        + 'static,
) -> Result<T> {
    let scorer = Arc::clone(scorer);
    tokio::task::spawn_blocking(move || {
        let mut s = scorer
            .lock()
            .map_err(|_| anyhow!("the language model lock is poisoned"))?;
        f(&mut s).map_err(|e| anyhow!("{e}"))
    })
    .await?
}

/// Scores `texts` after `history` on the blocking pool.
async fn llm_scores(
    scorer: &SharedScorer,
    instruction: &str,
    history: &[String],
    texts: &[String],
) -> Result<Vec<sayzen_planner::llm::CandidateLp>> {
    let (instruction, history, texts) = (instruction.to_string(), history.to_vec(), texts.to_vec());
    with_scorer(scorer, move |s| s.step(&instruction, &history, &texts)).await
}

/// Each candidate's affordance from the skill that would run it (1 for "done").
async fn affordances(
    session: &Session,
    keys: &Keys,
    skills: &[SkillSpec],
    candidates: &[Candidate],
) -> Result<Vec<f64>> {
    let mut affordance = vec![1.0; candidates.len()];
    for s in skills {
        let idx: Vec<usize> = (0..candidates.len())
            .filter(|&i| candidates[i].skill == s.name)
            .collect();
        if idx.is_empty() {
            continue;
        }
        let req = AffordanceRequest {
            header: Header::new("planner"),
            candidates: idx.iter().map(|&i| candidates[i].text.clone()).collect(),
        };
        let reply: AffordanceReply =
            bus::request(session, &keys.skill_affordance(&s.name), &req, ASK).await?;
        if reply.values.len() != idx.len() {
            return Err(anyhow!(
                "skill {} answered {} affordances for {} candidates",
                s.name,
                reply.values.len(),
                idx.len()
            ));
        }
        for (&i, v) in idx.iter().zip(reply.values) {
            affordance[i] = v;
        }
    }
    Ok(affordance)
}

/// One plan's inputs and what it reports.
pub struct PlanRequest<'a> {
    /// The plan's id.
    pub plan_id: &'a str,
    /// The instruction.
    pub instruction: &'a str,
    /// Success predicates checked when it ends with "done".
    pub success: &'a [Predicate],
    /// Turns true when a user cancels it.
    pub cancel: watch::Receiver<bool>,
    /// Numbers the events on `planner/events`.
    pub stamper: &'a mut Stamper,
}

/// Runs one plan to its end. `on_update` sees the plan's status after every change and
/// `on_event` every event (each is also published on `planner/events`).
pub async fn run_plan(
    session: &Session,
    keys: &Keys,
    scorer: &SharedScorer,
    cfg: &PlannerConfig,
    mut req: PlanRequest<'_>,
    on_update: &mut (dyn FnMut(&PlanStatus) + Send),
    on_event: &mut (dyn FnMut(&PlanEvent) + Send),
) -> Result<PlanStatus> {
    let events = bus::publisher(session, keys.planner_events()).await?;
    let (plan_id, instruction) = (req.plan_id, req.instruction);
    let mut skills = Vec::new();
    for s in SKILLS {
        let spec: SkillSpec = bus::get(session, &keys.skill_describe(s), ASK).await?;
        skills.push(spec);
    }
    let status = |plan: &Plan, state: PlanState| PlanStatus {
        header: Header::new("planner"),
        plan_id: plan_id.to_string(),
        instruction: instruction.to_string(),
        state,
        steps: plan.steps().to_vec(),
    };
    let stamper = &mut *req.stamper;
    let mut emit = |kind: PlanEventKind| {
        let ev = PlanEvent {
            header: stamper.next(0, now_ns()).with_plan(plan_id),
            plan_id: plan_id.to_string(),
            kind,
        };
        on_event(&ev);
        encode(&ev)
    };
    let (mut plan, mut cmd) = Plan::new(cfg.select.clone());
    on_update(&status(&plan, PlanState::Planning));
    let _ = events
        .put(emit(PlanEventKind::PlanStarted {
            instruction: instruction.to_string(),
            scoring: cfg.scoring.clone(),
        }))
        .await;
    let mut history: Vec<String> = Vec::new();
    // What each step's table was scored after, for its StepChosen event.
    let mut scored_after: (Vec<String>, bool) = (Vec::new(), false);
    let mut last: Vec<Candidate> = Vec::new();
    let mut looked_ahead = false;
    loop {
        if *req.cancel.borrow() && !plan.is_done() && !matches!(cmd, Command::Finish(_)) {
            cmd = plan.handle(Event::Cancel)?;
        }
        cmd = match cmd {
            Command::Score => {
                let state: WorldState = bus::get(session, &keys.sim_state(), ASK).await?;
                let candidates = prompt::candidates(&skills, &state, false);
                let texts: Vec<String> = candidates.iter().map(|c| c.text.clone()).collect();
                let refusal = match (&cfg.lookahead, looked_ahead) {
                    (Some(la), false) => {
                        looked_ahead = true;
                        // The look-ahead also asks about objects the table lacks.
                        let (la, skills, state) = (la.clone(), skills.clone(), state.clone());
                        let instruction = instruction.to_string();
                        let ahead = with_scorer(scorer, move |s| {
                            let absent = la.refuse_absent < 1.0;
                            look_ahead_state(&skills, &state, absent, &la, |h, t| {
                                s.step(&instruction, h, t)
                            })
                        })
                        .await?;
                        tracing::info!(
                            "plan {plan_id}: look-ahead {:?}{}",
                            ahead
                                .steps
                                .iter()
                                .map(|s| s.text.as_str())
                                .collect::<Vec<_>>(),
                            ahead
                                .refusal
                                .as_deref()
                                .map(|r| format!(": {r}"))
                                .unwrap_or_default()
                        );
                        ahead.refusal
                    }
                    _ => None,
                };
                match refusal {
                    Some(reason) => plan.handle(Event::Refuse(reason))?,
                    None => {
                        let afford = if cfg.affordances {
                            affordances(session, keys, &skills, &candidates).await?
                        } else {
                            vec![1.0; candidates.len()]
                        };
                        let lp = llm_scores(scorer, instruction, &history, &texts).await?;
                        let mut inputs = candidate_inputs(texts, &lp, &afford);
                        // Once the look-ahead has let a plan go ahead, "done" is no step until one
                        // has succeeded (after a failed first pick the model sees the same prompt
                        // as before it, and ending there would achieve nothing).
                        let done_ruled_out = cfg.lookahead.is_some() && history.is_empty();
                        if done_ruled_out {
                            rule_out_done(&mut inputs);
                        }
                        scored_after = (history.clone(), done_ruled_out);
                        last = candidates;
                        let table: Vec<ScoredCandidate> =
                            score_table(&inputs, cfg.select.normalise);
                        plan.handle(Event::Scored(table))?
                    }
                }
            }
            Command::Start { index, text } => {
                on_update(&status(&plan, PlanState::Executing { step: index }));
                if let Some(step) = plan.steps().get(index) {
                    let _ = events
                        .put(emit(PlanEventKind::StepChosen {
                            step: step.clone(),
                            history: scored_after.0.clone(),
                            done_ruled_out: scored_after.1,
                        }))
                        .await;
                }
                let skill = last
                    .iter()
                    .find(|c| c.text == text)
                    .map(|c| c.skill.clone())
                    .ok_or_else(|| anyhow!("no skill runs `{text}`"))?;
                let goal_id = format!("{plan_id}-{index}");
                plan.set_goal(index, &goal_id);
                let (outcome, reason) = tokio::select! {
                    r = async {
                        let running = start_goal(session, keys, &skill, plan_id, index, &text).await?;
                        let _ = events
                            .put(emit(PlanEventKind::StepStarted {
                                index,
                                goal_id: goal_id.clone(),
                                instance: running.instance.clone(),
                            }))
                            .await;
                        running.wait(session, keys).await
                    } => match r {
                        Ok(r) => (r.outcome, None),
                        // Without a sim there is nothing to retry on: the plan fails.
                        Err(e) if matches!(e.downcast_ref::<GoalLost>(), Some(GoalLost::Sim { .. })) => {
                            return Err(e);
                        }
                        Err(e) => {
                            tracing::warn!("step {index} `{text}`: {e:#}");
                            (Outcome::Failed, Some(format!("{e:#}")))
                        }
                    },
                    _ = async { let _ = req.cancel.wait_for(|c| *c).await; } => {
                        let cancel = CancelRequest { header: Header::new("planner"), id: goal_id.clone() };
                        if let Err(e) = bus::request::<_, CancelRequest>(session, &keys.skill_cancel(&skill), &cancel, ASK).await {
                            tracing::warn!("cancel goal {goal_id}: {e}");
                        }
                        (Outcome::Cancelled, None)
                    }
                };
                let _ = events
                    .put(emit(PlanEventKind::StepFinished {
                        index,
                        outcome,
                        reason,
                    }))
                    .await;
                if outcome == Outcome::Succeeded {
                    history.push(text);
                }
                plan.handle(Event::StepFinished(outcome))?
            }
            Command::Finish(mut state) => {
                if let Some(step) = plan.steps().last().filter(|s| s.text == DONE) {
                    let _ = events
                        .put(emit(PlanEventKind::StepChosen {
                            step: step.clone(),
                            history: scored_after.0.clone(),
                            done_ruled_out: scored_after.1,
                        }))
                        .await;
                }
                if state == PlanState::Succeeded && !req.success.is_empty() {
                    // Let the last placed block settle before judging.
                    tokio::time::sleep(Duration::from_millis(500)).await;
                    let world: WorldState = bus::get(session, &keys.sim_state(), ASK).await?;
                    let unmet: Vec<String> = req
                        .success
                        .iter()
                        .filter(|p| !p.holds(&world))
                        .map(|p| p.to_string())
                        .collect();
                    if !unmet.is_empty() {
                        state = PlanState::Failed {
                            reason: format!(
                                "the plan ended with done, but {} does not hold",
                                unmet.join(", ")
                            ),
                        };
                    }
                }
                // The book first: a client that sees the event then asks for the status
                // must find the end.
                let s = status(&plan, state.clone());
                on_update(&s);
                let _ = events.put(emit(PlanEventKind::PlanDone { state })).await;
                return Ok(s);
            }
        };
    }
}

/// Checks an instruction as it arrives: its text, its predicates.
pub fn check_instruction(ins: &Instruction) -> std::result::Result<Vec<Predicate>, String> {
    prompt::check_instruction(&ins.text)?;
    ins.success
        .iter()
        .map(|p| Predicate::parse(p).map_err(|e| e.to_string()))
        .collect()
}

struct Queued {
    plan_id: String,
    instruction: String,
    success: Vec<Predicate>,
}

/// What the planner knows: every plan's status, the queue, the running plan's cancel.
#[derive(Default)]
struct Book {
    plans: BTreeMap<String, PlanStatus>,
    order: VecDeque<String>,
    queue: VecDeque<Queued>,
    running: Option<(String, watch::Sender<bool>)>,
    next: u64,
    log: Option<PlanLog>,
}

impl Book {
    fn put(&mut self, s: PlanStatus) {
        if let Some(log) = self.log.as_mut() {
            log.append(&s);
        }
        self.remember(s);
    }

    fn remember(&mut self, s: PlanStatus) {
        if !self.plans.contains_key(&s.plan_id) {
            self.order.push_back(s.plan_id.clone());
        }
        self.plans.insert(s.plan_id.clone(), s);
        while self.order.len() > KEEP_PLANS {
            // Forget the oldest plan that has ended.
            let ended = self.order.iter().position(|id| {
                self.plans.get(id).is_some_and(|p| {
                    matches!(
                        p.state,
                        PlanState::Succeeded | PlanState::Failed { .. } | PlanState::Cancelled
                    )
                })
            });
            match ended {
                Some(i) => {
                    if let Some(id) = self.order.remove(i) {
                        self.plans.remove(&id);
                    }
                }
                None => break,
            }
        }
    }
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
    let z = |e: zenoh::Error| anyhow!("{e}");
    let zid = session.zid().to_string();
    let _token = session
        .liveliness()
        .declare_token(keys.alive("planner", &zid))
        .await
        .map_err(z)?;
    let instruct_q = session
        .declare_queryable(keys.planner_instruct())
        .await
        .map_err(z)?;
    let plans_q = session
        .declare_queryable(keys.planner_plan("**"))
        .await
        .map_err(z)?;
    let cancel_q = session
        .declare_queryable(keys.planner_cancel())
        .await
        .map_err(z)?;
    let status_q = session
        .declare_queryable(keys.actor_status("planner"))
        .await
        .map_err(z)?;
    let mut book = Book::default();
    if let Some(path) = &cfg.state {
        let (log, old) = PlanLog::open(path, KEEP_PLANS)?;
        tracing::info!("{} plans kept in {}", old.len(), path.display());
        for s in old {
            book.remember(s);
        }
        book.log = Some(log);
    }
    let book = Arc::new(Mutex::new(book));
    let wake = Arc::new(Notify::new());
    // Plan ids are unique across restarts of this planner: the session id, then a count.
    let stem: String = zid.chars().take(6).collect();

    // The runner: one plan at a time, in order.
    let mut stamper = Stamper::new("planner");
    let runner = {
        let (session, keys, book, wake, mut shutdown) = (
            session.clone(),
            keys.clone(),
            Arc::clone(&book),
            Arc::clone(&wake),
            shutdown.clone(),
        );
        tokio::spawn(async move {
            loop {
                // A shutdown seen while a plan ran is not seen again by `changed()`.
                if *shutdown.borrow() {
                    break;
                }
                let next = book.lock().ok().and_then(|mut b| {
                    let q = b.queue.pop_front()?;
                    let (tx, rx) = watch::channel(false);
                    b.running = Some((q.plan_id.clone(), tx));
                    Some((q, rx))
                });
                let Some((q, cancel)) = next else {
                    tokio::select! {
                        _ = wake.notified() => continue,
                        _ = shutdown.changed() => break,
                    }
                };
                let mut update = |s: &PlanStatus| {
                    if let Ok(mut b) = book.lock() {
                        b.put(s.clone());
                    }
                };
                let req = PlanRequest {
                    plan_id: &q.plan_id,
                    instruction: &q.instruction,
                    success: &q.success,
                    cancel,
                    stamper: &mut stamper,
                };
                let mut quiet = |_: &PlanEvent| {};
                let r = tokio::select! {
                    r = run_plan(&session, &keys, &scorer, &cfg, req, &mut update, &mut quiet) => r,
                    _ = shutdown.changed() => Err(anyhow!("the planner stopped")),
                };
                if let Err(e) = r {
                    tracing::warn!("plan {}: {e:#}", q.plan_id);
                    let failed = PlanEvent {
                        header: stamper.next(0, now_ns()).with_plan(&q.plan_id),
                        plan_id: q.plan_id.clone(),
                        kind: PlanEventKind::PlanDone {
                            state: PlanState::Failed {
                                reason: format!("{e:#}"),
                            },
                        },
                    };
                    if let Ok(mut b) = book.lock() {
                        if let Some(mut s) = b.plans.get(&q.plan_id).cloned() {
                            s.state = PlanState::Failed {
                                reason: format!("{e:#}"),
                            };
                            b.put(s);
                        }
                    }
                    let _ = bus::put(&session, &keys.planner_events(), &failed).await;
                }
                if let Ok(mut b) = book.lock() {
                    b.running = None;
                }
            }
        })
    };

    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    tracing::info!("planner ready");
    let mut counters = Counters::new("planner");
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            Ok(q) = instruct_q.recv_async() => {
                let Some(ins) = bus::decode_query::<Instruction>(&q, &mut counters).await else { continue };
                let preds = match check_instruction(&ins) {
                    Ok(p) => p,
                    Err(e) => {
                        counters.refused(q.key_expr().as_str(), &e);
                        bus::reply_error(&q, "bad_instruction", &e).await;
                        continue;
                    }
                };
                let accepted = book.lock().ok().and_then(|mut b| {
                    if b.queue.len() >= MAX_QUEUED { return None; }
                    b.next += 1;
                    let plan_id = format!("p{stem}-{}", b.next);
                    b.put(PlanStatus {
                        header: Header::new("planner"),
                        plan_id: plan_id.clone(),
                        instruction: ins.text.trim().to_string(),
                        state: PlanState::Accepted,
                        steps: Vec::new(),
                    });
                    b.queue.push_back(Queued { plan_id: plan_id.clone(), instruction: ins.text.trim().to_string(), success: preds });
                    Some(plan_id)
                });
                match accepted {
                    Some(plan_id) => {
                        wake.notify_one();
                        tracing::info!("plan {plan_id}: `{}`", ins.text.trim());
                        bus::reply(&q, &InstructReply { header: Header::new("planner"), plan_id: Some(plan_id), reason: None }).await;
                    }
                    None => bus::reply_error(&q, "busy", &format!("{MAX_QUEUED} plans are already waiting")).await,
                }
            }
            Ok(q) = plans_q.recv_async() => {
                counters.handled(q.key_expr().as_str());
                let prefix = keys.planner_plan("");
                let want = q.key_expr().as_str().strip_prefix(&prefix).unwrap_or("").to_string();
                let found: Vec<PlanStatus> = book.lock().map(|b| {
                    if want.contains('*') {
                        b.order.iter().filter_map(|id| b.plans.get(id).cloned()).collect()
                    } else {
                        b.plans.get(&want).cloned().into_iter().collect()
                    }
                }).unwrap_or_default();
                if found.is_empty() && !want.contains('*') {
                    let why = format!("no plan `{want}`");
                    counters.refused(q.key_expr().as_str(), &why);
                    bus::reply_error(&q, "unknown_plan", &why).await;
                }
                for s in found {
                    if let Err(e) = q.reply(keys.planner_plan(&s.plan_id), encode(&s)).await {
                        tracing::warn!("reply plan {}: {e}", s.plan_id);
                    }
                }
            }
            Ok(q) = cancel_q.recv_async() => {
                let Some(req) = bus::decode_query::<CancelRequest>(&q, &mut counters).await else { continue };
                let result = book.lock().map_err(|_| "the planner's book is poisoned".to_string()).and_then(|mut b| {
                    if let Some((id, tx)) = &b.running {
                        if *id == req.id { let _ = tx.send(true); return Ok(()); }
                    }
                    if let Some(i) = b.queue.iter().position(|x| x.plan_id == req.id) {
                        b.queue.remove(i);
                        if let Some(mut s) = b.plans.get(&req.id).cloned() {
                            s.state = PlanState::Cancelled;
                            b.put(s);
                        }
                        return Ok(());
                    }
                    match b.plans.get(&req.id) {
                        Some(p) => Err(format!("plan `{}` has already ended ({:?})", req.id, p.state)),
                        None => Err(format!("no plan `{}`", req.id)),
                    }
                });
                match result {
                    Ok(()) => bus::reply(&q, &req).await,
                    Err(e) => {
                        counters.refused(q.key_expr().as_str(), &e);
                        bus::reply_error(&q, "unknown_plan", &e).await
                    }
                }
            }
            Ok(q) = status_q.recv_async() => bus::reply(&q, &counters.status()).await,
        }
    }
    let _ = runner.await;
    Ok(())
}
