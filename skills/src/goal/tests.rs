//! Whole goals driven from their inputs alone.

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
        crate::data::start(&SimConfig::default(), 3, skill, Colours::Training, &mut rng).unwrap();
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
