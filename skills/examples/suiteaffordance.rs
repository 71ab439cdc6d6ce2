//! The learned affordances of every pick and place text in the scene of one suite
//! episode, before anything is done and after the scripted expert picks the block the
//! first `in`/`on` predicate names (what the planner's second step is scored on):
//! `cargo run --release -p sayzen-skills --example suiteaffordance -- MODELS_DIR SUITE.jsonl ID`.
use sayzen_schemas::vocab::Predicate;
use sayzen_schemas::{Header, SceneSpec};
use sayzen_sim::experts::{Expert, Task};
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::Skill;
use sayzen_skills::encoder::Encoder;
use sayzen_skills::value::ValueNet;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, dir, suite, id] = &args[..] else {
        eprintln!("usage: suiteaffordance MODELS_DIR SUITE.jsonl ID");
        std::process::exit(2);
    };
    let ep: serde_json::Value = std::fs::read_to_string(suite)?
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|ep| ep["id"] == id.as_str())
        .ok_or("no such episode")?;
    let scene: SceneSpec = serde_json::from_value(ep["scene"].clone())?;
    let first = ep["success"][0].as_str().unwrap_or_default();
    let block = match Predicate::parse(first)? {
        Predicate::In(a, _) | Predicate::On(a, _) | Predicate::Held(a) | Predicate::At(a, _) => a,
    };
    let enc = Encoder::from_cache()?;
    let value = |skill: Skill| {
        ValueNet::load(
            &std::path::Path::new(dir).join(format!("{}-film-value.safetensors", skill.name())),
        )
    };
    let (pick, place) = (value(Skill::Pick)?, value(Skill::Place)?);
    let mut world = World::new(SimConfig::default(), &scene)?;
    let show = |net: &ValueNet, skill: Skill, texts: &[String], world: &World| {
        let values = net.affordances(skill, &enc, texts, &world.observe(Header::new("x")))?;
        for (t, v) in texts.iter().zip(values) {
            println!("  {v:.3} {t}");
        }
        Ok::<_, Box<dyn std::error::Error>>(())
    };
    println!("{}: {}", id, ep["instruction"]);
    let picks: Vec<String> = scene
        .objects
        .iter()
        .map(|o| format!("pick up the {o}"))
        .collect();
    show(&pick, Skill::Pick, &picks, &world)?;
    sayzen_sim::experts::run(&mut world, &mut Expert::new(Task::Pick(block.clone())));
    println!("holding {:?}:", world.held());
    let places: Vec<String> = scene
        .objects
        .iter()
        .filter(|o| **o != block)
        .map(|o| match o.ends_with("bowl") {
            true => format!("place it in the {o}"),
            false => format!("place it on the {o}"),
        })
        .collect();
    show(&place, Skill::Place, &places, &world)?;
    Ok(())
}
