//! How well the scripted experts do over random episodes (`sayzen experts`).

use rand::{seq::SliceRandom, Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::{Header, SceneSpec};

use super::{run, Expert, Failure, Task};
use crate::predicates::ZONES;
use crate::scene::COLORS;
use crate::{SimConfig, World};

/// Success counts of one expert over random episodes.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ExpertReport {
    /// Expert name: `pick`, `place-in`, `place-on`, `place-at`.
    pub expert: String,
    /// Episodes run.
    pub episodes: u32,
    /// Episodes whose goal predicate held at the end.
    pub successes: u32,
    /// Success share.
    pub success_rate: f64,
    /// Mean ticks per run.
    pub mean_ticks: f64,
    /// First few failures, for diagnosis.
    pub failures: Vec<String>,
}

/// A random scene for episode `seed`: 2 to 4 blocks and 1 or 2 bowls of distinct colours.
pub fn random_scene(seed: u64) -> SceneSpec {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005a_17e5);
    let mut colors: Vec<&str> = COLORS.iter().map(|c| c.0).collect();
    colors.shuffle(&mut rng);
    let blocks = rng.gen_range(2..=4);
    let bowls = rng.gen_range(1..=2);
    let mut objects: Vec<String> = colors[..blocks]
        .iter()
        .map(|c| format!("{c} block"))
        .collect();
    colors.shuffle(&mut rng);
    objects.extend(colors[..bowls].iter().map(|c| format!("{c} bowl")));
    SceneSpec {
        objects,
        seed,
        poses: None,
    }
}

/// Runs each expert over `episodes` random episodes (seeds `0..episodes`): pick a random
/// block; then, from that held state, place it in a bowl, on another block, or at a zone.
pub fn evaluate(episodes: u32) -> Vec<ExpertReport> {
    let mut reports: Vec<ExpertReport> = sayzen_schemas::vocab::TASK_KINDS
        .iter()
        .map(|k| ExpertReport {
            expert: k.name().to_string(),
            ..Default::default()
        })
        .collect();
    let mut ticks = [0u64; sayzen_schemas::vocab::TASK_KINDS.len()];
    for e in 0..episodes as u64 {
        let scene = random_scene(e);
        let mut rng = ChaCha8Rng::seed_from_u64(e);
        let blocks = crate::scene::blocks(&scene);
        let bowls = crate::scene::bowls(&scene);
        let x = blocks[rng.gen_range(0..blocks.len())].clone();
        let others: Vec<&&String> = blocks.iter().filter(|b| ***b != x).collect();
        let places = [
            Task::PlaceIn(bowls[rng.gen_range(0..bowls.len())].clone()),
            Task::PlaceOn((*others[rng.gen_range(0..others.len())]).clone()),
            Task::PlaceAt(ZONES[rng.gen_range(0..ZONES.len())]),
        ];
        let Ok(mut world) = World::new(SimConfig::without_camera(), &scene) else {
            continue;
        };
        let mut record = |k: usize, task: &Task, world: &World, t: u32, why: Option<Failure>| {
            let r = &mut reports[k];
            r.episodes += 1;
            ticks[k] += t as u64;
            let ok = task.goal(&x).holds(&world.state(Header::new("eval")));
            if ok {
                r.successes += 1;
            } else if r.failures.len() < 5 {
                r.failures.push(format!(
                    "episode {e}: {}: {}",
                    task.text(),
                    why.map_or_else(|| "goal predicate false".to_string(), |w| w.to_string())
                ));
            }
            ok
        };
        let pick = Task::Pick(x.clone());
        let (t, why) = run(&mut world, &mut Expert::new(pick.clone()));
        if !record(pick.kind().id(), &pick, &world, t, why) {
            continue;
        }
        for task in &places {
            // Each place starts from the same held state: re-run the pick on a fresh world.
            // Deterministic, so it reaches the held state the first pick reached.
            let Ok(mut w) = World::new(SimConfig::without_camera(), &scene) else {
                continue;
            };
            run(&mut w, &mut Expert::new(pick.clone()));
            if w.held() != Some(x.as_str()) {
                continue;
            }
            let (t, why) = run(&mut w, &mut Expert::new(task.clone()));
            record(task.kind().id(), task, &w, t, why);
        }
    }
    for (k, r) in reports.iter_mut().enumerate() {
        r.success_rate = if r.episodes > 0 {
            r.successes as f64 / r.episodes as f64
        } else {
            0.0
        };
        r.mean_ticks = if r.episodes > 0 {
            ticks[k] as f64 / r.episodes as f64
        } else {
            0.0
        };
    }
    reports
}
