//! The skill actor: `describe`, `affordance`, `goal`, `cancel` queryables and the
//! `feedback` / `result` publications of DESIGN.md for one skill. A goal runs closed loop:
//! it answers every `sim/obs` (the sim's current one first) with an action on `sim/cmd`
//! that names the tick it answers, which is what drives a lockstep sim.
//!
//! A goal is driven by a [`SkillDriver`]: the learned, language-conditioned policy of
//! `sayzen_skills` (reads only `sim/obs`), or the scripted expert of `sayzen_sim::experts`
//! (privileged state from `sim/state`). What each observation is answered with, and when
//! the goal ends, is `sayzen_skills::goal::GoalLoop`'s call; which goals are taken,
//! `sayzen_skills::goal::accept_goal`'s.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use sayzen_schemas::vocab::{self, Task, SKILLS};
use sayzen_schemas::{
    decode, encode, AffordanceReply, AffordanceRequest, CancelRequest, GoalReply, Header, Keys,
    Observation, Outcome, SkillFeedback, SkillGoal, SkillResult, SkillSpec, Stamper, WorldState,
};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::goal::{self, Driver, GoalLoop};
use sayzen_skills::runner::SkillPolicy;
use sayzen_skills::value::ValueNet;
use tokio::sync::watch;
use zenoh::pubsub::Publisher;
use zenoh::query::Query;
use zenoh::Session;

use crate::bus::{self, now_ns, Counters};

/// Ticks a learned skill may run before its goal fails.
pub const TICK_BUDGET: u64 = 60;

/// How long a goal waits for the next observation.
const OBS_TIMEOUT: Duration = Duration::from_secs(3);

/// What drives a skill's goals.
#[derive(Clone)]
pub enum SkillDriver {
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

type Running = Arc<Mutex<BTreeMap<String, watch::Sender<bool>>>>;

/// One skill actor's state between queries.
struct SkillActor {
    session: Session,
    keys: Keys,
    skill: &'static str,
    /// `skills/<skill>`, the source of its messages.
    actor: String,
    spec: SkillSpec,
    driver: SkillDriver,
    counters: Counters,
    running: Running,
}

/// Runs one skill actor until `shutdown` turns true.
pub async fn run(
    session: Session,
    keys: Keys,
    skill: &'static str,
    driver: SkillDriver,
    mut shutdown: watch::Receiver<bool>,
    ready: Option<tokio::sync::oneshot::Sender<()>>,
) -> Result<()> {
    let spec = vocab::skill_spec(skill)
        .ok_or_else(|| anyhow!("unknown skill `{skill}` (known: {})", SKILLS.join(", ")))?;
    let describe_q = bus::queryable(&session, keys.skill_describe(skill)).await?;
    let afford_q = bus::queryable(&session, keys.skill_affordance(skill)).await?;
    let goal_q = bus::queryable(&session, keys.skill_goal(skill)).await?;
    let cancel_q = bus::queryable(&session, keys.skill_cancel(skill)).await?;
    let name = vocab::skill_actor(skill);
    let status_q = bus::queryable(&session, keys.actor_status(&name)).await?;
    let _token = bus::alive_token(&session, &keys, &name).await?;
    let actor = format!("skills/{skill}");
    let mut me = SkillActor {
        session,
        keys,
        skill,
        spec,
        driver,
        counters: Counters::new(&actor),
        actor,
        running: Arc::default(),
    };
    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            Ok(q) = describe_q.recv_async() => me.describe(&q).await,
            Ok(q) = afford_q.recv_async() => me.affordance(&q).await,
            Ok(q) = goal_q.recv_async() => me.goal(&q).await,
            Ok(q) = cancel_q.recv_async() => me.cancel(&q).await,
            Ok(q) = status_q.recv_async() => bus::reply(&q, &me.counters.status()).await,
        }
    }
    Ok(())
}

impl SkillActor {
    async fn describe(&mut self, q: &Query) {
        self.counters.handled(q.key_expr().as_str());
        let s = SkillSpec {
            header: Header::new(&self.actor),
            ..self.spec.clone()
        };
        bus::reply(q, &s).await;
    }

    async fn affordance(&mut self, q: &Query) {
        let Some(req) = bus::decode_query::<AffordanceRequest>(q, &mut self.counters).await else {
            return;
        };
        let values = match &self.driver {
            SkillDriver::Learned {
                encoder,
                value: Some(value),
                ..
            } => {
                self.learned_affordances(encoder, value, req.candidates)
                    .await
            }
            _ => self.scripted_affordances(&req.candidates).await,
        };
        match values {
            Ok(values) => {
                let reply = AffordanceReply {
                    header: Header::new(&self.actor),
                    values,
                };
                bus::reply(q, &reply).await
            }
            Err(e) => bus::reply_error(q, "internal", &format!("affordance: {e}")).await,
        }
    }

    async fn learned_affordances(
        &self,
        encoder: &Arc<Encoder>,
        value: &Arc<ValueNet>,
        candidates: Vec<String>,
    ) -> Result<Vec<f64>> {
        // The sim's current observation (in lockstep the last one published may belong
        // to the episode before a reset).
        let obs: Observation = bus::get(&self.session, &self.keys.sim_obs(), OBS_TIMEOUT)
            .await
            .map_err(|e| anyhow!("cannot read the sim's observation: {e}"))?;
        let sk = sayzen_skills::data::Skill::from_name(self.skill)
            .ok_or_else(|| anyhow!("no learned skill `{}`", self.skill))?;
        let (encoder, value) = (encoder.clone(), value.clone());
        tokio::task::spawn_blocking(move || value.affordances(sk, &encoder, &candidates, &obs))
            .await?
            .map_err(anyhow::Error::from)
    }

    async fn scripted_affordances(&self, candidates: &[String]) -> Result<Vec<f64>> {
        let state: WorldState = bus::get(
            &self.session,
            &self.keys.sim_state(),
            Duration::from_secs(2),
        )
        .await
        .map_err(|e| anyhow!("cannot read the world: {e}"))?;
        Ok(candidates
            .iter()
            .map(|c| f64::from(u8::from(sayzen_sim::experts::feasible(c, &state))))
            .collect())
    }

    async fn goal(&mut self, q: &Query) {
        let Some(goal) = bus::decode_query::<SkillGoal>(q, &mut self.counters).await else {
            return;
        };
        let zid = self.session.zid().to_string();
        // Addressed to another instance of this skill: not ours to answer.
        if goal.instance.as_deref().is_some_and(|i| i != zid) {
            return;
        }
        let busy = self.running.lock().map(|r| !r.is_empty()).unwrap_or(true);
        let mut reply = GoalReply {
            header: Header::new(&self.actor),
            goal_id: goal.goal_id.clone(),
            accepted: false,
            reason: None,
            instance: None,
        };
        let task = match goal::accept_goal(self.skill, &goal.text, &goal.goal_id, busy) {
            Ok(t) => t,
            Err(why) => {
                let why = why.to_string();
                self.counters.refused(q.key_expr().as_str(), &why);
                reply.reason = Some(why);
                return bus::reply(q, &reply).await;
            }
        };
        let (tx, rx) = watch::channel(false);
        if let Ok(mut r) = self.running.lock() {
            r.insert(goal.goal_id.clone(), tx);
        }
        reply.accepted = true;
        reply.instance = Some(zid);
        bus::reply(q, &reply).await;
        tracing::info!("{}: goal {} `{}`", self.actor, goal.goal_id, goal.text);
        let run = GoalRun {
            session: self.session.clone(),
            keys: self.keys.clone(),
            skill: self.skill,
            driver: self.driver.clone(),
            goal,
            task,
        };
        let running = self.running.clone();
        tokio::spawn(async move {
            let id = run.goal.goal_id.clone();
            if let Err(e) = run.run(rx).await {
                tracing::error!("goal {id}: {e}");
            }
            if let Ok(mut r) = running.lock() {
                r.remove(&id);
            }
        });
    }

    async fn cancel(&mut self, q: &Query) {
        let Some(req) = bus::decode_query::<CancelRequest>(q, &mut self.counters).await else {
            return;
        };
        let found = self
            .running
            .lock()
            .ok()
            .and_then(|r| r.get(&req.id).map(|tx| tx.send(true).is_ok()))
            .unwrap_or(false);
        if found {
            return bus::reply(q, &req).await;
        }
        let why = format!("no running goal `{}`", req.id);
        self.counters.refused(q.key_expr().as_str(), &why);
        bus::reply_error(q, "unknown_id", &why).await;
    }
}

/// One accepted goal, run to its end.
struct GoalRun {
    session: Session,
    keys: Keys,
    skill: &'static str,
    driver: SkillDriver,
    goal: SkillGoal,
    task: Task,
}

impl GoalRun {
    /// Answers observations until the goal ends: the sim's current one first (asked on
    /// `sim/obs`), then each that follows the tick last answered. In lockstep the sim
    /// waits for each answer, so a missing observation is the sim's fault and ends the
    /// goal with that said. What to answer is [`goal::GoalLoop`]'s call; this only reads
    /// the bus and publishes.
    async fn run(self, mut cancel: watch::Receiver<bool>) -> Result<()> {
        let obs_sub = bus::subscriber(&self.session, self.keys.sim_obs()).await?;
        let cmd_pub = bus::publisher(&self.session, self.keys.sim_cmd()).await?;
        let actor = format!("skills/{}", self.skill);
        let mut stamps = (Stamper::new(actor.clone()), Stamper::new(actor.clone()));
        let mut goal = match &self.driver {
            // The learned policy's conditioning: the goal's text, embedded once.
            SkillDriver::Learned {
                policy, encoder, ..
            } => match policy.condition(&self.task, &self.goal.text, |t| Ok(encoder.embed(t)?)) {
                Ok(cond) => GoalLoop::new(Driver::Learned { policy, cond }, TICK_BUDGET),
                Err(e) => {
                    let why = format!("cannot embed the goal text: {e}");
                    return self.finish(Outcome::Failed, 0, why).await;
                }
            },
            SkillDriver::Expert => GoalLoop::expert(self.task.clone()),
        };
        let key = self.keys.sim_obs();
        let mut next = match bus::get::<Observation>(&self.session, &key, OBS_TIMEOUT).await {
            Ok(o) => Some(o),
            Err(e) => {
                let why = format!("cannot read the sim's observation: {e}");
                return self.finish(Outcome::Failed, 0, why).await;
            }
        };
        let mut answered = None::<u64>;
        let end = loop {
            let obs = match next.take() {
                Some(o) => o,
                None => match self.next_obs(&obs_sub, &mut cancel, answered).await {
                    Ok(o) => o,
                    Err((o, why)) => break goal.interrupted(o, why),
                },
            };
            let turn = if goal.needs_state() {
                let key = self.keys.sim_state();
                match bus::get::<WorldState>(&self.session, &key, Duration::from_secs(2)).await {
                    Ok(state) => goal.on_obs(&obs, Some(&state)),
                    Err(e) => {
                        goal.end(Outcome::Failed, format!("cannot read the world: {e}"), &obs)
                    }
                }
            } else {
                goal.on_obs(&obs, None)
            };
            if let Some(answer) = turn.answer {
                self.answer(&cmd_pub, &mut stamps, answer).await;
                answered = Some(obs.tick);
            }
            if let Some(end) = turn.end {
                break end;
            }
        };
        self.finish(end.outcome, end.ticks, end.reason).await
    }

    /// The first observation after tick `answered`, or how the goal ends.
    async fn next_obs(
        &self,
        obs_sub: &bus::Subscriber,
        cancel: &mut watch::Receiver<bool>,
        answered: Option<u64>,
    ) -> std::result::Result<Observation, (Outcome, String)> {
        let key = self.keys.sim_obs();
        let deadline = tokio::time::Instant::now() + OBS_TIMEOUT;
        loop {
            let sample = tokio::select! {
                _ = cancel.changed() => return Err((Outcome::Cancelled, "cancelled".to_string())),
                s = tokio::time::timeout_at(deadline, obs_sub.recv_async()) => s,
            };
            let Ok(Ok(sample)) = sample else {
                let t = answered.map_or("its first tick".to_string(), |t| format!("tick {t}"));
                return Err((
                    Outcome::Failed,
                    format!(
                        "the sim sent no observation after {t} for {} s",
                        OBS_TIMEOUT.as_secs()
                    ),
                ));
            };
            match decode::<Observation>(&key, &sample.payload().to_bytes()) {
                Ok(o) if answered.is_none_or(|t| o.tick > t) => return Ok(o),
                Ok(_) => {}
                Err(e) => tracing::warn!("skills/{}: refused: {e}", self.skill),
            }
        }
    }

    /// Publishes `answer` and the goal's feedback.
    async fn answer(
        &self,
        cmd_pub: &Publisher<'static>,
        stamps: &mut (Stamper, Stamper),
        answer: goal::Answer,
    ) {
        let goal::Answer {
            action: mut a,
            tick,
            phase,
            ticks,
        } = answer;
        a.header = stamps.0.next(tick, now_ns());
        a.header.goal = Some(self.goal.goal_id.clone());
        a.header.plan = Some(self.goal.plan_id.clone());
        if let Err(e) = cmd_pub.put(encode(&a)).await {
            tracing::warn!("publish sim/cmd: {e}");
        }
        let mut fb = SkillFeedback {
            header: stamps.1.next(tick, now_ns()),
            goal_id: self.goal.goal_id.clone(),
            ticks,
            phase,
        };
        fb.header.goal = Some(self.goal.goal_id.clone());
        let key = self.keys.skill_feedback(self.skill, &self.goal.goal_id);
        let _ = bus::put(&self.session, &key, &fb).await;
    }

    async fn finish(&self, outcome: Outcome, ticks: u64, reason: String) -> Result<()> {
        let actor = format!("skills/{}", self.skill);
        let goal = &self.goal;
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
            "{actor}: goal {} {outcome} after {ticks} ticks: {}",
            goal.goal_id,
            result.reason
        );
        let key = self.keys.skill_result(self.skill, &goal.goal_id);
        bus::put(&self.session, &key, &result).await
    }
}
