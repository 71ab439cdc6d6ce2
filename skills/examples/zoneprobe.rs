//! A zone place tick by tick: after the expert's pick, the learned place is told "place
//! it on the right side" (then left) and each tick's tool position, action and
//! terminate probability are printed, with whether the block ended in the zone.
//! `cargo run --release -p sayzen-skills --example zoneprobe -- MODELS [SEEDS]`
use sayzen_schemas::Header;
use sayzen_sim::experts::{Expert, Task};
use sayzen_sim::predicates::Zone;
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::{scene, Colours};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::runner::SkillPolicy;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = std::path::PathBuf::from(args.first().map_or("models", |s| s.as_str()));
    let seeds: u64 = match args.get(1) {
        None => 4,
        Some(s) => s
            .parse()
            .map_err(|_| anyhow::anyhow!("SEEDS must be a count, not `{s}`"))?,
    };
    let enc = Encoder::from_cache()?;
    let place = SkillPolicy::load(&dir.join("place-film.safetensors"))?;
    place
        .check_camera(SimConfig::default().camera.as_ref())
        .map_err(|e| anyhow::anyhow!("the place policy: {e}"))?;
    for (z, text) in [
        (Zone::Right, "place it on the right side"),
        (Zone::Left, "place it on the left side"),
    ] {
        let task = Task::PlaceAt(z);
        let cond = place.condition(&task, text, |t: &str| Ok(enc.embed(t)?))?;
        for seed in 0..seeds {
            let s = scene(1_000 + seed, Colours::Training);
            let mut world = World::new(SimConfig::default(), &s)?;
            let x = sayzen_sim::scene::blocks(&s)[0].clone();
            sayzen_sim::experts::run(&mut world, &mut Expert::new(Task::Pick(x.clone())));
            println!("{text} seed {seed}");
            for t in 0..40 {
                let obs = world.observe(Header::new("p"));
                let (a, done) = place.act(&obs, &cond)?;
                let p = world.world_from_tool().translation.vector;
                if t % 2 == 0 || done > 0.5 || !a.suction {
                    println!("  t{t:02} tool {:+.3} {:+.3} {:.3} act {:+.3} {:+.3} {:+.3} suction {} done {done:.2}", p.x, p.y, p.z, a.dx, a.dy, a.dz, a.suction);
                }
                if done > 0.5 {
                    break;
                }
                world.step(&a);
            }
            let ok = task.goal(&x).holds(&world.state(Header::new("z")));
            println!("  success {ok}");
        }
    }
    Ok(())
}
