//! Closed-loop evaluation of a learned skill in the sim, in process: a policy drives a
//! world until its terminate head fires (no bus, no settle beyond five ticks of holding
//! still); the episodes the demonstrations come from, with a paraphrase; DAgger's
//! relabelled rollouts. A goal on the bus is [`crate::goal`]'s.

use candle_core::Result;
use sayzen_schemas::{Action, Header, Observation, WorldState};
use sayzen_sim::experts::{Expert, Task};
use sayzen_sim::{SimConfig, World};
use serde::Serialize;

use crate::data::{self, Colours, Paraphraser, Skill};
use crate::goal::{back_off, BACK_OFF_TICKS, SETTLE_TICKS};
use crate::runner::SkillPolicy;

/// [`drive`], and when the try did not reach `goal` (the skill's predicate, asked of the
/// world), a back-off and another try, up to `tries` in all. Returns the tries taken.
pub fn drive_with_retries(
    policy: &SkillPolicy,
    world: &mut World,
    cond: &[f32],
    max_ticks: u32,
    tries: u32,
    reached: &dyn Fn(&World) -> bool,
) -> Result<u32> {
    let mut taken = 0;
    while taken < tries.max(1) {
        if taken > 0 {
            for _ in 0..BACK_OFF_TICKS {
                match back_off(&world.observe(Header::new("eval"))) {
                    Some(a) => world.step(&a),
                    None => break,
                }
            }
        }
        drive(policy, world, cond, max_ticks, &mut |_| {})?;
        taken += 1;
        if reached(world) {
            break;
        }
    }
    Ok(taken)
}

/// Result of one closed-loop episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rollout {
    /// Episode seed.
    pub seed: u64,
    /// The instruction given.
    pub text: String,
    /// Whether it was one of the frozen paraphrases rather than the skill's own text.
    pub paraphrased: bool,
    /// The goal predicate held at the end.
    pub success: bool,
    /// The policy said it was done (rather than running out of ticks).
    pub terminated: bool,
    /// Ticks run.
    pub ticks: u32,
}

/// Runs `policy` in `world` until its terminate head fires or `max_ticks` pass, then
/// lets the world settle for five ticks with the suction as it was; `seen` gets every
/// observation the policy acted on. Returns (terminated, ticks).
pub fn drive(
    policy: &SkillPolicy,
    world: &mut World,
    cond: &[f32],
    max_ticks: u32,
    seen: &mut dyn FnMut(&Observation),
) -> Result<(bool, u32)> {
    let mut ticks = 0;
    let mut terminated = false;
    let mut suction = world.held().is_some();
    while ticks < max_ticks {
        let obs = world.observe(Header::new("eval"));
        let (a, done) = policy.act(&obs, cond)?;
        if done > policy.terminate_threshold {
            terminated = true;
            break;
        }
        seen(&obs);
        suction = a.suction;
        world.step(&a);
        ticks += 1;
    }
    for _ in 0..SETTLE_TICKS {
        world.step(&Action {
            suction,
            ..Default::default()
        });
    }
    Ok((terminated, ticks))
}

/// The world of episode `seed` of `skill` as a skill finds it (a place after the
/// expert's pick), the block the goal is about, the task and a paraphrase of it, drawn
/// from `seed × salt`; `None` when the scene or the opening pick fails.
fn episode_start(
    seed: u64,
    skill: Skill,
    colours: Colours,
    salt: u64,
) -> Option<(World, String, Task, String)> {
    let mut rng =
        <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed.wrapping_mul(salt));
    let (world, x, task) = data::start(&SimConfig::default(), seed, skill, colours, &mut rng)?;
    let text = Paraphraser::new().draw(&task, &mut rng);
    Some((world, x, task, text))
}

/// Runs `policy` on episode `seed` of `skill`: the same scenes and tasks as the
/// demonstrations (places start from the expert's pick), with a paraphrase of the task.
pub fn rollout(
    policy: &SkillPolicy,
    embed: &mut dyn FnMut(&str) -> Result<Vec<f32>>,
    seed: u64,
    skill: Skill,
    colours: Colours,
    max_ticks: u32,
) -> Result<Option<Rollout>> {
    Ok(rollout_to_end(policy, embed, seed, skill, colours, max_ticks)?.map(|(r, ..)| r))
}

/// [`rollout`], with the world's state at the end and the name of the block the goal
/// is about (for looking into failures: `--example failures`).
pub fn rollout_to_end(
    policy: &SkillPolicy,
    embed: &mut dyn FnMut(&str) -> Result<Vec<f32>>,
    seed: u64,
    skill: Skill,
    colours: Colours,
    max_ticks: u32,
) -> Result<Option<(Rollout, WorldState, Task, String)>> {
    let Some((mut world, x, task, text)) =
        episode_start(seed, skill, colours, 0x9e37_79b9_7f4a_7c15)
    else {
        return Ok(None);
    };
    let cond = policy.condition(&task, &text, &mut *embed)?;
    let (terminated, ticks) = drive(policy, &mut world, &cond, max_ticks, &mut |_| {})?;
    let end = world.state(Header::new("eval"));
    let success = task.goal(&x).holds(&end);
    let r = Rollout {
        seed,
        paraphrased: text != task.text(),
        text,
        success,
        terminated,
        ticks,
    };
    Ok(Some((r, end, task, x)))
}

/// DAgger (Ross et al. 2011): the policy drives episode `seed` of `skill` (in scenes of
/// `colours`) while the
/// expert, run alongside on the true state, labels every observation the policy
/// reaches. Returns those samples as an episode (what the expert would have done there),
/// or `None` when the scene or the place's opening pick fails.
pub fn relabelled(
    policy: &SkillPolicy,
    embed: &dyn Fn(&str) -> Result<Vec<f32>>,
    seed: u64,
    skill: Skill,
    colours: Colours,
    max_ticks: u32,
) -> Result<Option<data::Episode>> {
    let Some((mut world, _, task, text)) =
        episode_start(seed, skill, colours, 0x2545_f491_4f6c_dd1d)
    else {
        return Ok(None);
    };
    let cond = policy.condition(&task, &text, embed)?;
    let mut expert = Expert::new(task.clone());
    let mut samples = Vec::new();
    let mut suction = world.held().is_some();
    for _ in 0..max_ticks {
        let obs = world.observe(Header::new("dagger"));
        let target = data::target_in_image(&world, &task);
        let label = expert.act_on_state(&world.state(Header::new("dagger")));
        let (a, done) = policy.act(&obs, &cond)?;
        match label {
            sayzen_sim::experts::Step::Act(l) => {
                suction = l.suction;
                samples.push(data::Sample {
                    obs,
                    text: text.clone(),
                    action: l,
                    terminate: false,
                    target,
                });
            }
            sayzen_sim::experts::Step::Done => {
                samples.push(data::Sample {
                    obs,
                    text: text.clone(),
                    action: Action {
                        suction,
                        ..Default::default()
                    },
                    terminate: true,
                    target,
                });
                break;
            }
            sayzen_sim::experts::Step::Failed(_) => break,
        }
        if done > policy.terminate_threshold {
            break;
        }
        world.step(&a);
    }
    Ok(Some(data::Episode {
        skill,
        task,
        samples,
        success: true,
    }))
}
