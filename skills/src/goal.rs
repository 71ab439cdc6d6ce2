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
mod tests {
    use super::*;
    use crate::data::{Colours, Skill};
    use crate::params::Params;
    use crate::policy::{Policy, PolicyConfig, Variant};
    use sayzen_sim::{SimConfig, World};

    /// Where the cup is in an observation.
    fn at(position: [f64; 3]) -> Observation {
        let mut obs = Observation::default();
        obs.ee_pose.position = position;
        obs
    }

    #[test]
    fn going_home_rises_clear_first_then_crosses_and_stops_there() {
        // Above a tower, 15 cm up: straight up first, suction off.
        let mut p = [0.12, 0.08, 0.15];
        let first = go_home(&at(p)).unwrap();
        assert_eq!((first.dx, first.dy), (0.0, 0.0));
        assert!(first.dz > 0.0 && !first.suction);
        let mut ticks = 0;
        while let Some(a) = go_home(&at(p)) {
            assert!(a.dx.abs() <= MAX_STEP[0] && a.dy.abs() <= MAX_STEP[1]);
            assert!(a.dz.abs() <= MAX_STEP[2]);
            // Never across while still low.
            if a.dx != 0.0 || a.dy != 0.0 {
                assert!(p[2] > sayzen_sim::HOME[2] - 0.011, "across at z {}", p[2]);
            }
            p = [p[0] + a.dx, p[1] + a.dy, p[2] + a.dz];
            ticks += 1;
            assert!(ticks <= HOME_TICKS, "not home within {HOME_TICKS} ticks");
        }
        let home = sayzen_sim::HOME;
        assert!((p[0] - home[0]).hypot(p[1] - home[1]) < 0.01 && (p[2] - home[2]).abs() < 0.01);
    }

    #[test]
    fn after_a_goal_the_skill_settles_and_only_a_learned_place_goes_home() {
        let mut obs = at([0.12, 0.08, 0.15]);
        // A pick that succeeded holds its block: settle, then over.
        obs.gripper.holding = Some("red block".into());
        let mut after = AfterGoal::new(true, Outcome::Succeeded, &obs);
        for _ in 0..SETTLE_TICKS {
            assert!(!after.over());
            let (a, phase) = after.next(true, &obs).unwrap();
            assert_eq!((phase, a.suction), ("settle", true));
        }
        assert!(after.over());
        // A place that succeeded: settle, then home.
        obs.gripper.holding = None;
        let mut after = AfterGoal::new(true, Outcome::Succeeded, &obs);
        for _ in 0..SETTLE_TICKS {
            assert_eq!(after.next(false, &obs).unwrap().1, "settle");
        }
        assert!(!after.over());
        assert_eq!(after.next(false, &obs).unwrap().1, "home");
        // The experts, or a failed goal, do not go home.
        for after in [
            AfterGoal::new(false, Outcome::Succeeded, &obs),
            AfterGoal::new(true, Outcome::Failed, &obs),
        ] {
            let mut after = after;
            for _ in 0..SETTLE_TICKS {
                after.next(false, &obs);
            }
            assert!(after.over());
            assert_eq!(after.next(false, &obs), None);
        }
    }

    /// Plays `goal` on `world` to its end as the skill actor does: each observation in
    /// (with the state when the goal asks for it), each answer stepped. Returns the end
    /// and the phases answered.
    fn play(goal: &mut GoalLoop, world: &mut World) -> (GoalEnd, Vec<String>) {
        let mut phases = Vec::new();
        for _ in 0..400 {
            let obs = world.observe(Header::new("test"));
            let state = goal.needs_state().then(|| world.state(Header::new("test")));
            let turn = goal.on_obs(&obs, state.as_ref());
            if let Some(a) = turn.answer {
                assert_eq!(a.tick, obs.tick);
                phases.push(a.phase);
                world.step(&a.action);
            }
            if let Some(end) = turn.end {
                return (end, phases);
            }
        }
        panic!("the goal did not end within 400 observations: {phases:?}");
    }

    /// A seeded, untrained policy whose terminate head fires always (`threshold` below
    /// 0) or never (above 1).
    fn policy(threshold: f32) -> SkillPolicy {
        let cfg = PolicyConfig::new(Variant::Film);
        let net = Policy::new(&cfg, &mut Params::seeded(1)).unwrap();
        let mut p = SkillPolicy::new(net);
        p.terminate_threshold = threshold;
        p
    }

    fn start(skill: Skill) -> (World, Task) {
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let (world, _, task) =
            crate::data::start(&SimConfig::default(), 3, skill, Colours::Training, &mut rng)
                .unwrap();
        (world, task)
    }

    fn cond_of(policy: &SkillPolicy, task: &Task) -> Vec<f32> {
        policy
            .condition(task, &task.text(), |_| Ok(vec![0.0; 384]))
            .unwrap()
    }

    #[test]
    fn an_expert_goal_runs_on_the_state_to_its_end_then_settles_and_stays() {
        let (mut world, task) = start(Skill::Pick);
        let mut goal = GoalLoop::expert(task.clone());
        assert!(goal.needs_state());
        let (end, phases) = play(&mut goal, &mut world);
        assert_eq!(
            (end.outcome, end.reason.as_str()),
            (Outcome::Succeeded, "done")
        );
        assert!(world.held().is_some(), "the pick holds its block");
        // Every tick the expert acted is counted; then five answers of settle, no home.
        let settle = phases.iter().filter(|p| *p == "settle").count();
        assert_eq!(settle as u32, SETTLE_TICKS);
        assert_eq!(end.ticks as usize, phases.len() - settle);
        assert!(phases.iter().rev().take(settle).all(|p| p == "settle"));
        assert!(!goal.needs_state());
        // An expert given no state fails (the actor ends it with the bus's reason instead).
        let (mut world, task) = start(Skill::Pick);
        let mut goal = GoalLoop::expert(task);
        let obs = world.observe(Header::new("test"));
        let turn = goal.on_obs(&obs, None);
        assert_eq!(turn.answer.unwrap().phase, "settle");
        world.step(&Action::default());
        let (end, _) = play(&mut goal, &mut world);
        assert_eq!((end.outcome, end.ticks), (Outcome::Failed, 0));
    }

    #[test]
    fn a_learned_goal_out_of_budget_backs_off_then_fails_and_settles() {
        let (mut world, task) = start(Skill::Pick);
        // Down among the blocks, where a try that ran out of ticks hovers.
        for _ in 0..4 {
            world.step(&Action {
                dz: -0.04,
                ..Default::default()
            });
        }
        let p = policy(2.0);
        let cond = cond_of(&p, &task);
        let mut goal = GoalLoop::new(Driver::Learned { policy: &p, cond }, 1);
        assert!(!goal.needs_state());
        let (end, phases) = play(&mut goal, &mut world);
        assert_eq!(end.outcome, Outcome::Failed);
        assert!(
            end.reason.starts_with("tick budget of 1 ran out"),
            "{}",
            end.reason
        );
        assert_eq!(phases[0], "policy");
        let backed = phases.iter().filter(|p| *p == "back-off").count();
        assert!(backed >= 1 && backed as u32 <= BACK_OFF_TICKS, "{phases:?}");
        assert_eq!(end.ticks as usize, 1 + backed);
        assert_eq!(&phases[1 + backed..], ["settle"; SETTLE_TICKS as usize]);
        assert!(world.observe(Header::new("test")).ee_pose.position[2] > BACK_OFF_Z - 0.02);
    }

    #[test]
    fn a_learned_place_that_is_done_settles_then_goes_home_and_a_cancel_keeps_the_outcome() {
        let (mut world, task) = start(Skill::Place);
        let p = policy(-1.0);
        let cond = cond_of(&p, &task);
        // Let go of the block first, as a place does, away from home.
        for _ in 0..3 {
            world.step(&Action {
                dx: 0.05,
                dz: -0.03,
                ..Default::default()
            });
        }
        let mut goal = GoalLoop::new(Driver::Learned { policy: &p, cond }, 60);
        let (end, phases) = play(&mut goal, &mut world);
        assert_eq!((end.outcome, end.ticks), (Outcome::Succeeded, 0));
        assert!(
            end.reason.starts_with("terminate head fired"),
            "{}",
            end.reason
        );
        assert_eq!(
            &phases[..SETTLE_TICKS as usize],
            ["settle"; SETTLE_TICKS as usize]
        );
        let home = &phases[SETTLE_TICKS as usize..];
        assert!(
            !home.is_empty() && home.iter().all(|p| p == "home"),
            "{phases:?}"
        );
        let at = world.observe(Header::new("test")).ee_pose.position;
        let h = sayzen_sim::HOME;
        assert!((at[0] - h[0]).hypot(at[1] - h[1]) < 0.015, "{at:?}");
        // Cancelled in its settle: the goal had succeeded, and says so.
        let (world, task) = start(Skill::Place);
        let cond = cond_of(&p, &task);
        let mut goal = GoalLoop::new(Driver::Learned { policy: &p, cond }, 60);
        let obs = world.observe(Header::new("test"));
        assert_eq!(goal.on_obs(&obs, None).answer.unwrap().phase, "settle");
        let end = goal.interrupted(Outcome::Cancelled, "cancelled".into());
        assert_eq!(end.outcome, Outcome::Succeeded);
        // Cancelled while running: cancelled.
        let p = policy(2.0);
        let cond = cond_of(&p, &task);
        let mut goal = GoalLoop::new(Driver::Learned { policy: &p, cond }, 60);
        assert_eq!(goal.on_obs(&obs, None).answer.unwrap().phase, "policy");
        let end = goal.interrupted(Outcome::Cancelled, "cancelled".into());
        assert_eq!((end.outcome, end.ticks), (Outcome::Cancelled, 1));
    }
}
