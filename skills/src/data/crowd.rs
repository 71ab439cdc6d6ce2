//! Crowded targets ([`Colours::Crowded`]): the state the earlier steps of a plan leave
//! behind. A place's bowl already holds one or two blocks, or its block stands on
//! another (the third storey of a tower); a pick's block sits in a bowl or on another
//! block. The scripted experts arrange it before the episode starts, so the scene is a
//! training scene and the arrangement is seeded like everything else.

use rand::Rng;
use sayzen_schemas::Header;
use sayzen_sim::experts::{run, Expert, Task};
use sayzen_sim::World;

use super::Skill;

/// The task of a crowded episode in `scene`: a pick of any block; a place into a bowl
/// or, with a third block to build on, onto another block (half the time each).
pub(crate) fn task(
    scene: &sayzen_schemas::SceneSpec,
    skill: Skill,
    rng: &mut impl Rng,
) -> (String, Task) {
    let blocks = sayzen_sim::scene::blocks(scene);
    let bowls = sayzen_sim::scene::bowls(scene);
    let x = blocks[rng.gen_range(0..blocks.len())].clone();
    match skill {
        Skill::Pick => (x.clone(), Task::Pick(x)),
        Skill::Place => {
            let others: Vec<&String> = blocks.iter().copied().filter(|b| **b != x).collect();
            let task = if others.len() >= 2 && rng.gen_bool(0.5) {
                Task::PlaceOn(others[rng.gen_range(0..others.len())].clone())
            } else {
                Task::PlaceIn(bowls[rng.gen_range(0..bowls.len())].clone())
            };
            (x, task)
        }
    }
}

/// Moves `block` to `to` with the experts (a pick, then the place); whether the place's
/// goal holds after it.
fn carry(world: &mut World, block: &str, to: Task) -> bool {
    for t in [Task::Pick(block.to_string()), to.clone()] {
        if run(world, &mut Expert::new(t)).1.is_some() {
            return false;
        }
    }
    world.held().is_none() && to.goal(block).holds(&world.state(Header::new("crowd")))
}

/// Arranges `world` so that `task` (about block `x`) meets a crowded target: for a
/// place into a bowl, one or two other blocks put in it first; onto a block, that block
/// put on another first; for a pick, `x` put in a bowl or on another block first.
/// `None` when the scene lacks what it needs or an expert's move fails.
pub(crate) fn arrange(world: &mut World, x: &str, task: &Task, rng: &mut impl Rng) -> Option<()> {
    use sayzen_schemas::ObjectKind;
    let state = world.state(Header::new("crowd"));
    let names = |kind: ObjectKind| -> Vec<String> {
        state
            .objects
            .iter()
            .filter(|o| o.kind == kind)
            .map(|o| o.name.clone())
            .collect()
    };
    let (blocks, bowls) = (names(ObjectKind::Block), names(ObjectKind::Bowl));
    let others: Vec<&String> = blocks.iter().filter(|b| *b != x).collect();
    let ok = match task {
        Task::PlaceIn(bowl) => {
            let n = rng.gen_range(1..=2).min(others.len());
            others[..n]
                .iter()
                .all(|b| carry(world, b, Task::PlaceIn(bowl.clone())))
        }
        Task::PlaceOn(y) => {
            let base: Vec<&&String> = others.iter().filter(|b| **b != y).collect();
            let z = base.get(rng.gen_range(0..base.len().max(1)))?;
            carry(world, y, Task::PlaceOn((**z).clone()))
        }
        Task::Pick(_) => {
            let to = if others.is_empty() || rng.gen_bool(0.5) {
                Task::PlaceIn(bowls.get(rng.gen_range(0..bowls.len().max(1)))?.clone())
            } else {
                Task::PlaceOn(others[rng.gen_range(0..others.len())].clone())
            };
            carry(world, x, to)
        }
        Task::PlaceAt(_) => false,
    };
    ok.then_some(())
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use sayzen_schemas::{Header, WorldState};
    use sayzen_sim::experts::Task;
    use sayzen_sim::predicates::Predicate;
    use sayzen_sim::SimConfig;

    use super::super::{demonstrate, start, Colours, Paraphraser, Skill, Variation};

    /// Whether `block` rests in a bowl or on another block in `state`.
    fn raised(state: &WorldState, block: &str) -> bool {
        state.objects.iter().any(|o| {
            Predicate::In(block.into(), o.name.clone()).holds(state)
                || Predicate::On(block.into(), o.name.clone()).holds(state)
        })
    }

    #[test]
    fn crowded_episodes_start_with_their_target_crowded_and_the_expert_still_succeeds() {
        let cfg = SimConfig::without_camera();
        let (mut started, mut crowded) = (0, 0);
        for seed in 0..24u64 {
            for skill in [Skill::Pick, Skill::Place] {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let Some((world, x, task)) = start(&cfg, seed, skill, Colours::Crowded, &mut rng)
                else {
                    continue;
                };
                started += 1;
                let state = world.state(Header::new("t"));
                let others_in = |bowl: &str| {
                    state
                        .objects
                        .iter()
                        .filter(|o| o.name != x)
                        .any(|o| Predicate::In(o.name.clone(), bowl.into()).holds(&state))
                };
                crowded += match &task {
                    Task::Pick(b) => raised(&state, b),
                    Task::PlaceIn(bowl) => others_in(bowl),
                    Task::PlaceOn(y) => raised(&state, y),
                    Task::PlaceAt(_) => false,
                } as u32;
                if skill == Skill::Place {
                    assert_eq!(world.held(), Some(x.as_str()), "a place starts holding");
                }
            }
        }
        assert!(started >= 40, "{started}/48 episodes started");
        assert_eq!(crowded, started, "every started episode is crowded");
        // The expert's demonstrations there succeed, so training has them to learn from.
        let phrases = Paraphraser::new();
        let ok = (0..24u64)
            .filter_map(|seed| {
                let skill = [Skill::Pick, Skill::Place][seed as usize % 2];
                demonstrate(
                    &cfg,
                    seed,
                    skill,
                    Colours::Crowded,
                    &phrases,
                    60,
                    Variation::default(),
                )
            })
            .filter(|e| e.success)
            .count();
        assert!(ok >= 20, "{ok}/24 crowded demonstrations succeeded");
    }
}
