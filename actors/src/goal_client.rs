//! The skill-goal client: send a goal to one live instance of a skill, watch that
//! instance and the sim while it runs, wait for its result. What the planner actor and
//! `sayzen demo` use.

use std::time::Duration;

use anyhow::{bail, Result};
use sayzen_schemas::vocab::{self, SIM};
use sayzen_schemas::{GoalReply, Header, Keys, SkillGoal, SkillResult};

use crate::bus::{self, Subscriber, ASK};

/// Why a running goal ended without a result from its skill.
#[derive(Debug, thiserror::Error)]
pub enum GoalLost {
    /// The skill actor that took the goal is gone.
    #[error(
        "the {skill} actor {instance} that ran goal {goal} is gone (its liveliness token vanished)"
    )]
    Instance {
        /// Skill.
        skill: String,
        /// Its session id.
        instance: String,
        /// Goal id.
        goal: String,
    },
    /// No sim is alive any more.
    #[error("the sim is gone (its liveliness token vanished) while goal {goal} ran")]
    Sim {
        /// Goal id.
        goal: String,
    },
}

/// A goal a skill accepted, and what watches it.
pub struct RunningGoal {
    skill: String,
    goal_id: String,
    /// The session id of the skill actor that took it.
    pub instance: Option<String>,
    results: Subscriber,
    skill_alive: Option<Subscriber>,
    sim_alive: Subscriber,
}

/// How long a skill has for one goal.
const GOAL_TIMEOUT: Duration = Duration::from_secs(120);

/// The instance ids (last key chunk) of the liveliness tokens matching `pattern`, sorted.
async fn live_instances(session: &zenoh::Session, pattern: &str) -> Result<Vec<String>> {
    let tokens = bus::live_tokens(session, pattern, Duration::from_secs(2)).await?;
    let mut out: Vec<String> = tokens
        .iter()
        .filter_map(|k| k.rsplit('/').next().map(str::to_string))
        .collect();
    out.sort();
    out.dedup();
    Ok(out)
}

/// Sends goal `<plan>-<k>` with `text` to `skill`; returns once it is accepted, with the
/// liveliness of the skill actor that took it and of the sim being watched.
pub async fn start_goal(
    session: &zenoh::Session,
    keys: &Keys,
    skill: &str,
    plan: &str,
    k: usize,
    text: &str,
) -> Result<RunningGoal> {
    let z = |e: zenoh::Error| anyhow::Error::from_boxed(e);
    let goal_id = vocab::goal_id(plan, k);
    let results = bus::subscriber(session, keys.skill_result(skill, &goal_id)).await?;
    let sim_alive = session
        .liveliness()
        .declare_subscriber(keys.alive(SIM, "*"))
        .await
        .map_err(z)?;
    // One live instance takes the goal: a query reaches every instance of the skill, and
    // two that both took it would both drive the arm.
    let instance = live_instances(session, &keys.alive(&vocab::skill_actor(skill), "*"))
        .await?
        .into_iter()
        .next();
    let goal = SkillGoal {
        header: Header::new(vocab::PLANNER),
        goal_id: goal_id.clone(),
        plan_id: plan.into(),
        text: text.into(),
        instance,
    };
    let reply: GoalReply = bus::request(session, &keys.skill_goal(skill), &goal, ASK).await?;
    if !reply.accepted {
        bail!(
            "skill {skill} refused `{text}`: {}",
            reply.reason.unwrap_or_default()
        );
    }
    let mut skill_alive = None;
    if let Some(instance) = &reply.instance {
        let key = keys.alive(&vocab::skill_actor(skill), instance);
        skill_alive = Some(
            session
                .liveliness()
                .declare_subscriber(&key)
                .await
                .map_err(z)?,
        );
        // It may have died between its reply and the subscription.
        let alive = session
            .liveliness()
            .get(&key)
            .timeout(Duration::from_secs(2))
            .await
            .map_err(z)?;
        if alive.recv_async().await.is_err() {
            return Err(GoalLost::Instance {
                skill: skill.into(),
                instance: instance.clone(),
                goal: goal_id,
            }
            .into());
        }
    }
    Ok(RunningGoal {
        skill: skill.into(),
        goal_id,
        instance: reply.instance,
        results,
        skill_alive,
        sim_alive,
    })
}

impl RunningGoal {
    /// Waits for the goal's result, or for the skill actor or the last sim to vanish.
    pub async fn wait(self, session: &zenoh::Session, keys: &Keys) -> Result<SkillResult> {
        let gone = |s: &zenoh::sample::Sample| s.kind() == zenoh::sample::SampleKind::Delete;
        let skill_gone = async {
            match &self.skill_alive {
                Some(sub) => loop {
                    match sub.recv_async().await {
                        Ok(s) if gone(&s) => break,
                        Ok(_) => {}
                        Err(_) => std::future::pending::<()>().await,
                    }
                },
                None => std::future::pending::<()>().await,
            }
        };
        let sim_gone = async {
            loop {
                match self.sim_alive.recv_async().await {
                    Ok(s) if gone(&s) => {
                        // Gone only if no sim is left.
                        let left = match session
                            .liveliness()
                            .get(keys.alive(SIM, "*"))
                            .timeout(Duration::from_millis(500))
                            .await
                        {
                            Ok(r) => r.recv_async().await.is_ok(),
                            Err(_) => false,
                        };
                        if !left {
                            break;
                        }
                    }
                    Ok(_) => {}
                    Err(_) => std::future::pending::<()>().await,
                }
            }
        };
        tokio::select! {
            r = tokio::time::timeout(GOAL_TIMEOUT, self.results.recv_async()) => {
                let sample = r
                    .map_err(|_| anyhow::anyhow!("no result from the {} skill within {GOAL_TIMEOUT:?}", self.skill))?
                    .map_err(anyhow::Error::from_boxed)?;
                Ok(sayzen_schemas::decode(sample.key_expr().as_str(), &sample.payload().to_bytes())?)
            }
            _ = skill_gone => Err(GoalLost::Instance {
                skill: self.skill.clone(),
                instance: self.instance.clone().unwrap_or_default(),
                goal: self.goal_id.clone(),
            }.into()),
            _ = sim_gone => Err(GoalLost::Sim { goal: self.goal_id.clone() }.into()),
        }
    }
}

/// Sends goal `<plan>-<k>` with `text` to `skill` and waits for its result.
pub async fn send_goal(
    session: &zenoh::Session,
    keys: &Keys,
    skill: &str,
    plan: &str,
    k: usize,
    text: &str,
) -> Result<SkillResult> {
    start_goal(session, keys, skill, plan, k, text)
        .await?
        .wait(session, keys)
        .await
}
