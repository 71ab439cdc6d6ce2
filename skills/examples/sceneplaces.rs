//! The place half of each scene of a suite whose first predicate is `in(A, B)` or
//! `on(A, B)`: A picked by the learned pick (in lockstep, tries after back-offs), then
//! the place value of every place text and the learned place of the suite's own goal:
//! `cargo run --release -p sayzen-skills --example sceneplaces -- SUITE.jsonl [MODELS [TRIES]]`.
use sayzen_schemas::{Header, SceneSpec};
use sayzen_sim::experts::Task;
use sayzen_sim::predicates::Predicate;
use sayzen_sim::{SimConfig, World};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::rollout::drive_with_retries;
use sayzen_skills::runner::{condition, SkillPolicy};
use sayzen_skills::value::ValueNet;

fn main() -> anyhow::Result<()> {
    let suite = std::env::args().nth(1).expect("suite");
    let dir = std::path::PathBuf::from(std::env::args().nth(2).unwrap_or("models".into()));
    let tries: u32 = std::env::args()
        .nth(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let enc = Encoder::from_cache()?;
    let pick = SkillPolicy::load(&dir.join("pick-film.safetensors"))?;
    let place = SkillPolicy::load(&dir.join("place-film.safetensors"))?;
    let value = ValueNet::load(&dir.join("place-film-value.safetensors"))?;
    let (mut ok, mut all) = (0, 0);
    for line in std::fs::read_to_string(&suite)?.lines() {
        let v: serde_json::Value = serde_json::from_str(line)?;
        let scene: SceneSpec = serde_json::from_value(v["scene"].clone())?;
        let id = v["id"].as_str().unwrap_or("?");
        let Some(first) = v["success"][0].as_str() else {
            continue;
        };
        let goal_text = match Predicate::parse(first) {
            Ok(Predicate::In(a, b)) => (a, format!("place it in the {b}")),
            Ok(Predicate::On(a, b)) => (a, format!("place it on the {b}")),
            _ => continue,
        };
        let (block, goal) = goal_text;
        let mut world = World::new(SimConfig::default(), &scene)?;
        let text = format!("pick up the {block}");
        let task = Task::parse(&text).expect("task");
        let cond = pick.condition(&task, &text, |t: &str| Ok(enc.embed(t)?))?;
        let b = block.clone();
        drive_with_retries(&pick, &mut world, &cond, 60, tries, &|w: &World| {
            w.held() == Some(b.as_str())
        })?;
        if world.held() != Some(block.as_str()) {
            println!("{id:22} pick of the {block} failed");
            continue;
        }
        let obs = world.observe(Header::new("probe"));
        let texts: Vec<String> = scene
            .objects
            .iter()
            .filter(|o| **o != block)
            .map(|o| {
                if o.ends_with("bowl") {
                    format!("place it in the {o}")
                } else {
                    format!("place it on the {o}")
                }
            })
            .collect();
        let values = value.affordances(sayzen_skills::data::Skill::Place, &enc, &texts, &obs)?;
        let table: Vec<String> = texts
            .iter()
            .zip(&values)
            .map(|(t, v)| format!("{} {v:.2}", t.trim_start_matches("place it ")))
            .collect();
        let task = Task::parse(&goal).expect("task");
        let cond = condition(place.config(), &task, &goal, |t: &str| Ok(enc.embed(t)?))?;
        let pred = task.goal(&block);
        drive_with_retries(&place, &mut world, &cond, 60, tries, &|w: &World| {
            pred.holds(&w.state(Header::new("probe")))
        })?;
        let done = pred.holds(&world.state(Header::new("probe")));
        all += 1;
        ok += done as u32;
        let ee = obs.ee_pose.position;
        println!(
            "{id:22} {goal:30} placed {done:5} | held at ({:.2},{:.2},{:.2}) | {}",
            ee[0],
            ee[1],
            ee[2],
            table.join(", ")
        );
    }
    println!("{ok}/{all}");
    Ok(())
}
