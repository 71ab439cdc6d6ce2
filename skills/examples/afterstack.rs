//! The pick value of a block still on the table after the scripted experts stacked two
//! others (the state a tower's second pick meets, where `sayzen eval` finds plans
//! "stuck"), with the arm where the place left it and after it moved home: whether the
//! arm above the tower is what the value network does not see past.
//! `cargo run --release -p sayzen-skills --example afterstack -- MODELS_DIR SUITE.jsonl`
//! (every episode whose first two predicates are `on(B, A)`, `on(C, B)`).
use sayzen_schemas::vocab::Predicate;
use sayzen_schemas::{Header, SceneSpec};
use sayzen_sim::experts::{run, Expert, Task};
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::Skill;
use sayzen_skills::encoder::Encoder;
use sayzen_skills::goal::{go_home, HOME_TICKS};
use sayzen_skills::value::ValueNet;

/// Takes the arm home as the skill actor does after a place ([`go_home`]).
fn home(world: &mut World) {
    for _ in 0..HOME_TICKS {
        match go_home(&world.observe(Header::new("home"))) {
            Some(a) => world.step(&a),
            None => return,
        };
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(dir), Some(suite)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: afterstack MODELS_DIR SUITE.jsonl");
        std::process::exit(2);
    };
    let enc = Encoder::from_cache()?;
    let pick = ValueNet::load(&std::path::Path::new(dir).join("pick-film-value.safetensors"))?;
    let (mut n, mut low_there, mut low_home) = (0, 0, 0);
    for line in std::fs::read_to_string(suite)?.lines() {
        let ep: serde_json::Value = serde_json::from_str(line)?;
        let preds: Vec<Predicate> = ep["success"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|p| Predicate::parse(p.as_str()?).ok())
            .collect();
        let (Some(Predicate::On(b, a)), Some(Predicate::On(c, _))) = (preds.first(), preds.get(1))
        else {
            continue;
        };
        let scene: SceneSpec = serde_json::from_value(ep["scene"].clone())?;
        let mut world = World::new(SimConfig::default(), &scene)?;
        for t in [Task::Pick(b.clone()), Task::PlaceOn(a.clone())] {
            run(&mut world, &mut Expert::new(t));
        }
        let text = vec![format!("pick up the {c}")];
        let value =
            |w: &World| pick.affordances(Skill::Pick, &enc, &text, &w.observe(Header::new("v")));
        let there = value(&world)?[0];
        home(&mut world);
        let home = value(&world)?[0];
        n += 1;
        low_there += usize::from(there < 0.05);
        low_home += usize::from(home < 0.05);
        println!("{}: {} after the stack: {there:.3} with the arm where the place left it, {home:.3} at home", ep["id"].as_str().unwrap_or("?"), text[0]);
    }
    println!("{n} episodes: under 0.05 in {low_there} with the arm as left, {low_home} at home");
    Ok(())
}
