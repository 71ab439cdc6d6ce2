//! The skill actor: `describe`, `affordance`, `goal`, `cancel` queryables and the
//! `feedback` / `result` publications of DESIGN.md for one skill. A goal runs closed loop:
//! every `sim/obs` it asks the policy for an action and publishes it on `sim/cmd`.
//!
//! A goal is driven by a [`Driver`]: the learned, language-conditioned policy of
//! `sayzen_skills` (reads only `sim/obs`; ends when its terminate head fires, on cancel,
//! or when the tick budget runs out), or the scripted expert of `sayzen_sim::experts`
//! (privileged state from `sim/state`).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use sayzen_schemas::{
    decode, encode, Action, AffordanceReply, AffordanceRequest, CancelRequest, GoalReply, Header,
    Keys, ObjectKind, Observation, Outcome, SkillFeedback, SkillGoal, SkillResult, SkillSpec,
    Stamper, WorldState,
};
use sayzen_sim::experts::{Expert, Step, Task};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::runner::{self, SkillPolicy};
use sayzen_skills::value::ValueNet;
use tokio::sync::watch;
use zenoh::Session;

use crate::bus::{self, now_ns, Counters};

/// The skills sayzen has, by name.
pub const SKILLS: [&str; 2] = ["pick", "place"];

/// Ticks a learned skill may run before its goal fails.
pub const TICK_BUDGET: u64 = 60;

/// What drives a skill's goals.
#[derive(Clone)]
pub enum Driver {
    /// The scripted expert, reading privileged state.
    Expert,
    /// A learned policy conditioned on the goal's text.
    Learned {
        /// The policy.
        policy: Arc<SkillPolicy>,
        /// The instruction encoder (shared; it caches embeddings).
        encoder: Arc<Encoder>,
        /// The learned value function (affordance), when one is trained.
        value: Option<Arc<ValueNet>>,
    },
}

/// The language templates of a skill (`sayzen_sim::experts::templates`).
pub use sayzen_sim::experts::templates as spec;

fn skill_of(task: &Task) -> &'static str {
    match task {
        Task::Pick(_) => "pick",
        _ => "place",
    }
}

/// Whether the expert could carry out `text` in `state`: 1 feasible, 0 not (the learned
/// value functions replace this).
pub fn scripted_affordance(text: &str, state: &WorldState) -> f64 {
    let Some(task) = Task::parse(text) else {
        return 0.0;
    };
    let find = |n: &str| state.objects.iter().find(|o| o.name == n);
    let ok = match (&task, &state.held) {
        (Task::Pick(x), None) => match find(x) {
            Some(o) if o.kind == ObjectKind::Block => !state.objects.iter().any(|b| {
                b.name != o.name
                    && b.kind == ObjectKind::Block
                    && (b.pose.position[0] - o.pose.position[0])
                        .hypot(b.pose.position[1] - o.pose.position[1])
                        < 0.04
                    && b.pose.position[2] > o.pose.position[2] + 0.02
            }),
            _ => false,
        },
        (Task::PlaceIn(y), Some(_)) => find(y).is_some_and(|o| o.kind == ObjectKind::Bowl),
        (Task::PlaceOn(y), Some(h)) => {
            y != h && find(y).is_some_and(|o| o.kind == ObjectKind::Block)
        }
        (Task::PlaceAt(_), Some(_)) => true,
        _ => false,
    };
    if ok {
        1.0
    } else {
        0.0
    }
}

type Running = Arc<Mutex<BTreeMap<String, watch::Sender<bool>>>>;

/// Runs one skill actor until `shutdown` turns true.
pub async fn run(
    session: Session,
    keys: Keys,
    skill: &'static str,
    driver: Driver,
    mut shutdown: watch::Receiver<bool>,
    ready: Option<tokio::sync::oneshot::Sender<()>>,
) -> Result<()> {
    let z = |e: zenoh::Error| anyhow!("{e}");
    let (templates, args) = spec(skill)
        .ok_or_else(|| anyhow!("unknown skill `{skill}` (known: {})", SKILLS.join(", ")))?;
    let describe_q = session
        .declare_queryable(keys.skill_describe(skill))
        .await
        .map_err(z)?;
    let afford_q = session
        .declare_queryable(keys.skill_affordance(skill))
        .await
        .map_err(z)?;
    let goal_q = session
        .declare_queryable(keys.skill_goal(skill))
        .await
        .map_err(z)?;
    let cancel_q = session
        .declare_queryable(keys.skill_cancel(skill))
        .await
        .map_err(z)?;
    let actor = format!("skills/{skill}");
    let status_q = session
        .declare_queryable(keys.actor_status(&format!("skills-{skill}")))
        .await
        .map_err(z)?;
    let _token = session
        .liveliness()
        .declare_token(keys.alive(&format!("skills-{skill}"), &session.zid().to_string()))
        .await
        .map_err(z)?;
    let mut counters = Counters::new(&actor);
    let running: Running = Arc::default();
    // The latest observation, for the learned affordance (kept as bytes; decoded when asked).
    let learned_value = matches!(&driver, Driver::Learned { value: Some(_), .. });
    let obs_sub = if learned_value {
        Some(
            session
                .declare_subscriber(keys.sim_obs())
                .await
                .map_err(z)?,
        )
    } else {
        None
    };
    let mut latest_obs: Option<Vec<u8>> = None;
    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            Ok(q) = describe_q.recv_async() => {
                counters.handled(q.key_expr().as_str());
                let s = SkillSpec { header: Header::new(&actor), name: skill.into(), templates: templates.clone(), args: args.clone() };
                bus::reply(&q, &s).await;
            }
            Ok(sample) = async { match &obs_sub { Some(sub) => sub.recv_async().await, None => std::future::pending().await } } => {
                latest_obs = Some(sample.payload().to_bytes().to_vec());
            }
            Ok(q) = afford_q.recv_async() => {
                let Some(req) = bus::decode_query::<AffordanceRequest>(&q, &mut counters).await else { continue };
                if let Driver::Learned { encoder, value: Some(value), .. } = &driver {
                    let obs = match &latest_obs {
                        Some(bytes) => decode::<Observation>(&keys.sim_obs(), bytes).map_err(|e| anyhow!("{e}")),
                        None => Err(anyhow!("no observation from the sim yet")),
                    };
                    let (encoder, value) = (encoder.clone(), value.clone());
                    let candidates = req.candidates.clone();
                    let values = match (obs, sayzen_skills::data::Skill::from_name(skill)) {
                        (Ok(obs), Some(sk)) => tokio::task::spawn_blocking(move || value.affordances(sk, &encoder, &candidates, &obs))
                            .await
                            .map_err(|e| anyhow!("{e}"))
                            .and_then(|r| r.map_err(|e| anyhow!("{e}"))),
                        (Ok(_), None) => Err(anyhow!("no learned skill `{skill}`")),
                        (Err(e), _) => Err(e),
                    };
                    match values {
                        Ok(values) => bus::reply(&q, &AffordanceReply { header: Header::new(&actor), values }).await,
                        Err(e) => bus::reply_error(&q, "internal", &format!("affordance: {e}")).await,
                    }
                    continue;
                }
                match bus::get::<WorldState>(&session, &keys.sim_state(), Duration::from_secs(2)).await {
                    Ok(state) => {
                        let values = req.candidates.iter().map(|c| scripted_affordance(c, &state)).collect();
                        bus::reply(&q, &AffordanceReply { header: Header::new(&actor), values }).await;
                    }
                    Err(e) => bus::reply_error(&q, "internal", &format!("cannot read the world: {e}")).await,
                }
            }
            Ok(q) = goal_q.recv_async() => {
                let Some(goal) = bus::decode_query::<SkillGoal>(&q, &mut counters).await else { continue };
                // Addressed to another instance of this skill: not ours to answer.
                if goal.instance.as_deref().is_some_and(|i| i != session.zid().to_string()) {
                    continue;
                }
                let key = q.key_expr().as_str().to_string();
                let mut refuse = |why: String| {
                    counters.refused(&key, &why);
                    GoalReply { header: Header::new(&actor), goal_id: goal.goal_id.clone(), accepted: false, reason: Some(why), instance: None }
                };
                let task = match Task::parse(&goal.text) {
                    Some(t) if skill_of(&t) == skill => t,
                    _ => { bus::reply(&q, &refuse(format!("`{}` is not a {skill} skill text", goal.text))).await; continue; }
                };
                if sayzen_schemas::keys::check_chunk(&goal.goal_id).is_err() {
                    bus::reply(&q, &refuse(format!("goal id `{}` is not a valid key chunk", goal.goal_id))).await;
                    continue;
                }
                let busy = running.lock().map(|r| !r.is_empty()).unwrap_or(true);
                if busy {
                    bus::reply(&q, &refuse("another goal is running".into())).await;
                    continue;
                }
                let (tx, rx) = watch::channel(false);
                if let Ok(mut r) = running.lock() { r.insert(goal.goal_id.clone(), tx); }
                bus::reply(&q, &GoalReply { header: Header::new(&actor), goal_id: goal.goal_id.clone(), accepted: true, reason: None, instance: Some(session.zid().to_string()) }).await;
                tracing::info!("{actor}: goal {} `{}`", goal.goal_id, goal.text);
                let (session, keys, running, driver) = (session.clone(), keys.clone(), running.clone(), driver.clone());
                tokio::spawn(async move {
                    let id = goal.goal_id.clone();
                    if let Err(e) = run_goal(&session, &keys, skill, &driver, goal, task, rx).await {
                        tracing::error!("goal {id}: {e}");
                    }
                    if let Ok(mut r) = running.lock() { r.remove(&id); }
                });
            }
            Ok(q) = cancel_q.recv_async() => {
                let Some(req) = bus::decode_query::<CancelRequest>(&q, &mut counters).await else { continue };
                let found = running.lock().ok().and_then(|r| r.get(&req.id).map(|tx| tx.send(true).is_ok())).unwrap_or(false);
                if found {
                    bus::reply(&q, &req).await;
                } else {
                    let why = format!("no running goal `{}`", req.id);
                    counters.refused(q.key_expr().as_str(), &why);
                    bus::reply_error(&q, "unknown_id", &why).await;
                }
            }
            Ok(q) = status_q.recv_async() => bus::reply(&q, &counters.status()).await,
        }
    }
    Ok(())
}

async fn run_goal(
    session: &Session,
    keys: &Keys,
    skill: &str,
    driver: &Driver,
    goal: SkillGoal,
    task: Task,
    mut cancel: watch::Receiver<bool>,
) -> Result<()> {
    let z = |e: zenoh::Error| anyhow!("{e}");
    let obs_sub = session
        .declare_subscriber(keys.sim_obs())
        .await
        .map_err(z)?;
    let cmd_pub = bus::publisher(session, keys.sim_cmd()).await?;
    let actor = format!("skills/{skill}");
    let mut cmd_stamp = Stamper::new(actor.clone());
    let mut fb_stamp = Stamper::new(actor.clone());
    let mut expert = Expert::new(task.clone());
    // The learned policy's conditioning: the goal's text, embedded once.
    let cond = match driver {
        Driver::Learned {
            policy, encoder, ..
        } => match encoder.embed(&goal.text) {
            Ok(e) => Some(policy.condition(&task, &e)),
            Err(e) => {
                return finish(
                    session,
                    keys,
                    skill,
                    &goal,
                    Outcome::Failed,
                    0,
                    format!("cannot embed the goal text: {e}"),
                )
                .await
            }
        },
        Driver::Expert => None,
    };
    let obs_key = keys.sim_obs();
    let mut ticks = 0u64;
    let (outcome, reason) = loop {
        tokio::select! {
            _ = cancel.changed() => break (Outcome::Cancelled, "cancelled".to_string()),
            sample = tokio::time::timeout(Duration::from_secs(3), obs_sub.recv_async()) => {
                let Ok(Ok(sample)) = sample else { break (Outcome::Failed, "no observation from the sim for 3 s".to_string()) };
                let (action, tick, phase): (Action, u64, String) = match (driver, &cond) {
                    (Driver::Learned { policy, .. }, Some(cond)) => {
                        let obs = match decode::<Observation>(&obs_key, &sample.payload().to_bytes()) {
                            Ok(o) => o,
                            Err(e) => { tracing::warn!("{actor}: refused: {e}"); continue; }
                        };
                        // Out of ticks: back off above the scene before failing, so that
                        // a retry starts over instead of where this try hovered.
                        let backing_off = ticks >= TICK_BUDGET;
                        if backing_off {
                            match runner::back_off(&obs) {
                                Some(a) if ticks < TICK_BUDGET + u64::from(runner::BACK_OFF_TICKS) => (a, obs.tick, "back-off".to_string()),
                                _ => break (Outcome::Failed, format!("tick budget of {TICK_BUDGET} ran out before the policy said done (backed off)")),
                            }
                        } else {
                            match policy.act(&obs, cond) {
                                Ok((_, done)) if done > policy.terminate_threshold => break (Outcome::Succeeded, format!("terminate head fired (p = {done:.2})")),
                                Ok((a, _)) => (a, obs.tick, "policy".to_string()),
                                Err(e) => break (Outcome::Failed, format!("policy: {e}")),
                            }
                        }
                    }
                    _ => {
                        let state: WorldState = match bus::get(session, &keys.sim_state(), Duration::from_secs(2)).await {
                            Ok(s) => s,
                            Err(e) => break (Outcome::Failed, format!("cannot read the world: {e}")),
                        };
                        match expert.act(&state) {
                            Step::Act(a) => (a, state.tick, expert.phase().to_string()),
                            Step::Done => break (Outcome::Succeeded, "done".to_string()),
                            Step::Failed(why) => break (Outcome::Failed, why),
                        }
                    }
                };
                let mut a = action;
                a.header = cmd_stamp.next(tick, now_ns());
                a.header.goal = Some(goal.goal_id.clone());
                a.header.plan = Some(goal.plan_id.clone());
                if let Err(e) = cmd_pub.put(encode(&a)).await { tracing::warn!("publish sim/cmd: {e}"); }
                ticks += 1;
                let mut fb = SkillFeedback { header: fb_stamp.next(tick, now_ns()), goal_id: goal.goal_id.clone(), ticks, phase };
                fb.header.goal = Some(goal.goal_id.clone());
                let _ = bus::put(session, &keys.skill_feedback(skill, &goal.goal_id), &fb).await;
            }
        }
    };
    finish(session, keys, skill, &goal, outcome, ticks, reason).await
}

async fn finish(
    session: &Session,
    keys: &Keys,
    skill: &str,
    goal: &SkillGoal,
    outcome: Outcome,
    ticks: u64,
    reason: String,
) -> Result<()> {
    let actor = format!("skills/{skill}");
    let mut result = SkillResult {
        header: Header::new(&actor),
        goal_id: goal.goal_id.clone(),
        outcome,
        ticks,
        reason,
    };
    result.header.stamp_ns = now_ns();
    result.header.goal = Some(goal.goal_id.clone());
    result.header.plan = Some(goal.plan_id.clone());
    tracing::info!(
        "{actor}: goal {} {:?} after {ticks} ticks: {}",
        goal.goal_id,
        outcome,
        result.reason
    );
    bus::put(session, &keys.skill_result(skill, &goal.goal_id), &result).await
}
