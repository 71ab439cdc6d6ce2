//! One goal of a skill, sans-io: an observation in (and, for the scripted expert, the
//! world's state), the action that answers it or how the goal ended out. [`GoalLoop`]
//! holds the whole lifecycle of a goal, for the learned and the expert drivers alike:
//! the tick budget and the back-off when it runs out, the terminate decision, then what
//! is sent after the goal ([`AfterGoal`]: the settle, and the arm home after a learned
//! place). The skill actor only receives, calls [`GoalLoop::on_obs`] and publishes; the
//! tests below drive whole goals on a sim from these inputs alone.

use sayzen_schemas::vocab::Task;
use sayzen_schemas::{Action, Header, Observation, Outcome, WorldState};
use sayzen_sim::experts::{Expert, Step};

use crate::features::MAX_STEP;
use crate::runner::SkillPolicy;

/// Height a learned skill backs off to after it failed, metres: above every object and
/// the experts' travel height, where the camera sees the table below the cup.
pub const BACK_OFF_Z: f64 = 0.25;
/// Ticks a back-off may take (a rise from the table at 5 cm a tick takes 5).
pub const BACK_OFF_TICKS: u32 = 12;

/// The next step of a back-off after a failed try: straight up to [`BACK_OFF_Z`], the
/// suction as it is (a place that failed still holds its block); `None` once there.
/// A policy that hovered beside a block sees the same image again if it stays, and
/// hovers again; from above the scene it starts over, as it was trained to (measured
/// in docs/SKILLS.md: the dev suite's picks, 55/64 on one try, 59/64 with two more
/// tries after a back-off).
pub fn back_off(obs: &Observation) -> Option<Action> {
    let dz = BACK_OFF_Z - obs.ee_pose.position[2];
    if dz < 0.01 {
        return None;
    }
    Some(Action {
        header: Header::new("back-off"),
        dz: dz.min(MAX_STEP[2]),
        suction: obs.gripper.suction,
        ..Default::default()
    })
}

/// The next step home after a goal that left nothing held: straight up to
/// [`sayzen_sim::HOME`]'s height first (clear of what it just built), then across to it;
/// `None` once within 1 cm. Where a place lets go the arm stands above the bowl or the
/// tower, between the camera and part of the table, and the next pick's value and policy
/// were trained from near home: after a stack, the pick value of a block still on the
/// table was 0.002–0.26 with the arm left above the tower and 0.82–0.97 at home
/// (`--example afterstack`, docs/EVAL.md).
pub fn go_home(obs: &Observation) -> Option<Action> {
    let [x, y, z] = obs.ee_pose.position;
    let home = sayzen_sim::HOME;
    let rise = home[2] - z;
    let (dx, dy, dz) = if rise > 0.01 {
        (0.0, 0.0, rise)
    } else {
        (home[0] - x, home[1] - y, rise)
    };
    if dx.hypot(dy) < 0.01 && dz.abs() < 0.01 {
        return None;
    }
    Some(Action {
        header: Header::new("home"),
        dx: dx.clamp(-MAX_STEP[0], MAX_STEP[0]),
        dy: dy.clamp(-MAX_STEP[1], MAX_STEP[1]),
        dz: dz.clamp(-MAX_STEP[2], MAX_STEP[2]),
        suction: false,
        ..Default::default()
    })
}

/// Most ticks [`go_home`] takes after a goal.
pub const HOME_TICKS: u32 = 20;

/// What a skill sends once its goal has ended: [`SETTLE_TICKS`] answers that hold still
/// with the suction as it was (so that what was released has landed), then, after a
/// learned goal that succeeded with nothing held (a place), up to [`HOME_TICKS`] steps
/// of [`go_home`].
#[derive(Clone, Debug, PartialEq)]
pub struct AfterGoal {
    home: bool,
    sent: u32,
}

impl AfterGoal {
    /// After a goal of a `learned` skill that ended with `outcome`, on `obs`.
    pub fn new(learned: bool, outcome: Outcome, obs: &Observation) -> AfterGoal {
        AfterGoal {
            home: learned && outcome == Outcome::Succeeded && obs.gripper.holding.is_none(),
            sent: 0,
        }
    }

    /// The answer to `obs` and its phase (`settle` or `home`); `None` when there is
    /// nothing more to send. `suction` is the goal's last.
    pub fn next(&mut self, suction: bool, obs: &Observation) -> Option<(Action, &'static str)> {
        let step = if self.sent < SETTLE_TICKS {
            let hold = Action {
                suction,
                ..Default::default()
            };
            Some((hold, "settle"))
        } else if self.home && self.sent < SETTLE_TICKS + HOME_TICKS {
            go_home(obs).map(|a| (a, "home"))
        } else {
            None
        };
        self.sent += u32::from(step.is_some());
        step
    }

    /// Whether the answers sent are all there are, without waiting for another
    /// observation: the settle is done and the arm does not go home.
    pub fn over(&self) -> bool {
        self.sent >= SETTLE_TICKS && !self.home
    }
}

/// What a learned skill does on one observation of a running goal.
#[derive(Clone, Debug, PartialEq)]
pub enum GoalTick {
    /// Send this action; the phase it belongs to (`policy` or `back-off`).
    Act(Action, &'static str),
    /// The goal ends so, for this reason.
    End(Outcome, String),
}

/// Ticks a skill holds still after its goal ends (the suction as it was), so that a
/// released block has landed before the next step is planned.
pub const SETTLE_TICKS: u32 = 5;

/// One tick of a learned goal that has run `ticks` ticks: the policy's action until its
/// terminate head fires; out of its `budget`, a back-off above the scene before it fails
/// (so that a retry starts over instead of where this try hovered).
pub fn goal_tick(
    policy: &SkillPolicy,
    obs: &Observation,
    cond: &[f32],
    ticks: u64,
    budget: u64,
) -> GoalTick {
    if ticks >= budget {
        return match back_off(obs) {
            Some(a) if ticks < budget + u64::from(BACK_OFF_TICKS) => GoalTick::Act(a, "back-off"),
            _ => GoalTick::End(
                Outcome::Failed,
                format!("tick budget of {budget} ran out before the policy said done (backed off)"),
            ),
        };
    }
    match policy.act(obs, cond) {
        Ok((_, done)) if done > policy.terminate_threshold => GoalTick::End(
            Outcome::Succeeded,
            format!("terminate head fired (p = {done:.2})"),
        ),
        Ok((a, _)) => GoalTick::Act(a, "policy"),
        Err(e) => GoalTick::End(Outcome::Failed, format!("policy: {e}")),
    }
}

/// Whether a skill takes a goal: its text must be one of `skill`'s own (a [`Task`] of
/// that skill), its id a valid key chunk, and no other goal may be running. Returns the
/// task, or why not in words.
pub fn accept_goal(
    skill: &str,
    text: &str,
    goal_id: &str,
    busy: bool,
) -> std::result::Result<Task, GoalRefused> {
    let task = match Task::parse(text) {
        Some(t) if t.skill() == skill => t,
        _ => {
            return Err(GoalRefused::NotThisSkill {
                text: text.to_string(),
                skill: skill.to_string(),
            })
        }
    };
    if sayzen_schemas::keys::check_chunk(goal_id).is_err() {
        return Err(GoalRefused::BadId(goal_id.to_string()));
    }
    if busy {
        return Err(GoalRefused::Busy);
    }
    Ok(task)
}

/// Why a skill does not take a goal ([`accept_goal`]).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GoalRefused {
    /// A text that is not one of this skill's.
    #[error("`{text}` is not a {skill} skill text")]
    NotThisSkill {
        /// The goal's text.
        text: String,
        /// The skill.
        skill: String,
    },
    /// A goal id that cannot be a key chunk.
    #[error("goal id `{0}` is not a valid key chunk")]
    BadId(String),
    /// Another goal is running.
    #[error("another goal is running")]
    Busy,
}

/// What drives a goal.
pub enum Driver<'a> {
    /// A learned policy, and the goal text's conditioning ([`SkillPolicy::condition`]).
    Learned {
        /// The policy.
        policy: &'a SkillPolicy,
        /// The conditioning of the goal's text.
        cond: Vec<f32>,
    },
    /// The scripted expert of `sayzen_sim::experts`, reading privileged state.
    Expert(Box<Expert>),
}

/// An action that answers one observation.
#[derive(Clone, Debug, PartialEq)]
pub struct Answer {
    /// The action.
    pub action: Action,
    /// The tick it answers (the expert's: the tick of the state it read).
    pub tick: u64,
    /// What the skill is doing (`policy`, `back-off`, an expert's phase, `settle`, `home`).
    pub phase: String,
    /// The goal's ticks so far, for its feedback.
    pub ticks: u64,
}

/// How a goal ended.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalEnd {
    /// Its outcome.
    pub outcome: Outcome,
    /// Why, in words.
    pub reason: String,
    /// The ticks it ran (the settle and the way home not counted).
    pub ticks: u64,
}

/// What to do about one observation: send an answer, end the goal, or both (the last
/// answer of the settle, after which no observation is awaited). Neither: wait for the
/// next observation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Turn {
    /// The answer to send.
    pub answer: Option<Answer>,
    /// The goal is over.
    pub end: Option<GoalEnd>,
}

/// One running goal ([the module's doc](self)).
pub struct GoalLoop<'a> {
    driver: Driver<'a>,
    budget: u64,
    ticks: u64,
    suction: bool,
    ended: Option<(Outcome, String, AfterGoal)>,
}

impl<'a> GoalLoop<'a> {
    /// A goal driven by `driver`; a learned one fails after `budget` ticks (and a
    /// back-off) without its terminate head firing.
    pub fn new(driver: Driver<'a>, budget: u64) -> GoalLoop<'a> {
        GoalLoop {
            driver,
            budget,
            ticks: 0,
            suction: false,
            ended: None,
        }
    }

    /// A goal of `task` by its scripted expert.
    pub fn expert(task: Task) -> GoalLoop<'a> {
        GoalLoop::new(Driver::Expert(Box::new(Expert::new(task))), 0)
    }

    /// Whether the next [`GoalLoop::on_obs`] needs the world's state: the expert's goal,
    /// still running.
    pub fn needs_state(&self) -> bool {
        self.ended.is_none() && matches!(self.driver, Driver::Expert(_))
    }

    /// The answer to `obs`, and whether the goal is over. `state` is the world's state
    /// for the expert ([`GoalLoop::needs_state`]); an expert without it fails.
    pub fn on_obs(&mut self, obs: &Observation, state: Option<&WorldState>) -> Turn {
        if self.ended.is_none() {
            let step = match (&mut self.driver, state) {
                (Driver::Learned { policy, cond }, _) => {
                    match goal_tick(policy, obs, cond, self.ticks, self.budget) {
                        GoalTick::Act(a, phase) => Ok((a, obs.tick, phase.to_string())),
                        GoalTick::End(o, why) => Err((o, why)),
                    }
                }
                (Driver::Expert(expert), Some(state)) => match expert.act(state) {
                    Step::Act(a) => Ok((a, state.tick, expert.phase().to_string())),
                    Step::Done => Err((Outcome::Succeeded, "done".to_string())),
                    Step::Failed(why) => Err((Outcome::Failed, why.to_string())),
                },
                (Driver::Expert(_), None) => Err((Outcome::Failed, "no world state".into())),
            };
            match step {
                Ok((action, tick, phase)) => {
                    self.suction = action.suction;
                    self.ticks += 1;
                    return Turn {
                        answer: Some(Answer {
                            action,
                            tick,
                            phase,
                            ticks: self.ticks,
                        }),
                        end: None,
                    };
                }
                Err((o, why)) => return self.end(o, why, obs),
            }
        }
        self.after(obs)
    }

    /// Ends the goal on `obs` with `outcome` for `reason` (the world's state could not
    /// be read, say); what follows a goal is still sent, starting with `obs`'s answer.
    pub fn end(&mut self, outcome: Outcome, reason: String, obs: &Observation) -> Turn {
        if self.ended.is_none() {
            let learned = matches!(self.driver, Driver::Learned { .. });
            self.ended = Some((outcome, reason, AfterGoal::new(learned, outcome, obs)));
        }
        self.after(obs)
    }

    /// The goal is over without another observation (it was cancelled, or the sim
    /// stopped sending): how it ended, if it had, else `outcome` for `reason`.
    pub fn interrupted(&mut self, outcome: Outcome, reason: String) -> GoalEnd {
        let (outcome, reason) = match self.ended.take() {
            Some((o, why, _)) => (o, why),
            None => (outcome, reason),
        };
        GoalEnd {
            outcome,
            reason,
            ticks: self.ticks,
        }
    }

    /// The answer after the goal ended (settle, home), and whether that is the last.
    fn after(&mut self, obs: &Observation) -> Turn {
        let ticks = self.ticks;
        let Some((outcome, reason, after)) = self.ended.as_mut() else {
            return Turn::default();
        };
        let end = |o: &mut Outcome, why: &mut String| GoalEnd {
            outcome: *o,
            reason: std::mem::take(why),
            ticks,
        };
        match after.next(self.suction, obs) {
            None => Turn {
                answer: None,
                end: Some(end(outcome, reason)),
            },
            Some((action, phase)) => Turn {
                answer: Some(Answer {
                    action,
                    tick: obs.tick,
                    phase: phase.into(),
                    ticks,
                }),
                end: after.over().then(|| end(outcome, reason)),
            },
        }
    }
}

#[cfg(test)]
mod tests;
