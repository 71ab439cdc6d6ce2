//! The scripted experts where the earlier steps of a plan have crowded the target: three,
//! four and five blocks into one bowl, and towers of three, four and five.
//!
//! `cargo run --release -p sayzen-sim --example crowded -- [EPISODES]` prints, for each
//! case, how many episodes end with every goal predicate holding, and how the others end.
//! It measures what the sim can hold: a plan asking for more than the experts can build
//! here cannot be carried out by a learned skill either.

use rand::{seq::SliceRandom, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::{Header, SceneSpec};
use sayzen_sim::experts::{run, Expert, Task};
use sayzen_sim::scene::COLORS;
use sayzen_sim::{SimConfig, World};

/// Runs `steps` (object to pick, where it goes) one after another; whether every goal
/// holds at the end, and the first failure or unmet goal.
fn chain(scene: &SceneSpec, steps: &[(String, Task)]) -> Result<(), String> {
    let mut world = World::new(SimConfig::without_camera(), scene).map_err(|e| e.to_string())?;
    for (x, place) in steps {
        for task in [Task::Pick(x.clone()), place.clone()] {
            let (_, why) = run(&mut world, &mut Expert::new(task.clone()));
            if let Some(why) = why {
                return Err(format!("{}: {why}", task.text()));
            }
        }
    }
    let state = world.state(Header::new("crowded"));
    for (x, place) in steps {
        let goal = place.goal(x);
        if !goal.holds(&state) {
            let p = state.objects.iter().find(|o| &o.name == x).unwrap();
            let [px, py, pz] = p.pose.position;
            return Err(format!(
                "{goal} does not hold ({x} at {px:.3}, {py:.3}, {pz:.3})"
            ));
        }
    }
    Ok(())
}

fn main() {
    let episodes: u64 = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("EPISODES: a number"))
        .unwrap_or(50);
    let cases = [
        (3, true),
        (4, true),
        (5, true),
        (3, false),
        (4, false),
        (5, false),
    ];
    for (n, into_bowl) in cases {
        let case = match into_bowl {
            true => format!("{n} blocks into one bowl"),
            false => format!("a tower of {n}"),
        };
        let mut ok = 0;
        let mut fails = Vec::new();
        for e in 0..episodes {
            let mut rng = ChaCha8Rng::seed_from_u64(e ^ 0xc0de);
            let mut colours: Vec<&str> = COLORS.iter().map(|c| c.0).collect();
            colours.shuffle(&mut rng);
            let blocks: Vec<String> = colours[..n].iter().map(|c| format!("{c} block")).collect();
            let mut objects = blocks.clone();
            let steps: Vec<(String, Task)> = if into_bowl {
                let bowl = format!("{} bowl", colours[n]);
                objects.push(bowl.clone());
                blocks
                    .iter()
                    .map(|b| (b.clone(), Task::PlaceIn(bowl.clone())))
                    .collect()
            } else {
                blocks
                    .windows(2)
                    .map(|w| (w[1].clone(), Task::PlaceOn(w[0].clone())))
                    .collect()
            };
            let scene = SceneSpec {
                objects,
                seed: 1_000 + e,
                poses: None,
            };
            match chain(&scene, &steps) {
                Ok(()) => ok += 1,
                Err(why) => fails.push(format!("episode {e}: {why}")),
            }
        }
        println!("{case}: {ok}/{episodes}");
        for f in fails.iter().take(8) {
            println!("  {f}");
        }
    }
}
