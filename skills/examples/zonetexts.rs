//! The learned place on every zone, under each of several wordings of the zone task:
//! after the expert's pick of a block, the place policy is given the text and driven
//! for 60 ticks; success is the block in the zone.
//! `cargo run --release -p sayzen-skills --example zonetexts -- N [MODELS] [WORDING…]`,
//! where a wording is a template with `{zone}` (e.g. `place it on the {zone} side`)
//! (the predicates' word: top, bottom, left, right) and `{side}` is the zone as the
//! skill texts name it (far, near, left, right).
use sayzen_schemas::Header;
use sayzen_sim::experts::{Expert, Task};
use sayzen_sim::predicates::{Zone, ZONES};
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::{scene, Colours};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::rollout::drive;
use sayzen_skills::runner::SkillPolicy;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: u64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(10);
    let dir = std::path::PathBuf::from(args.get(1).cloned().unwrap_or("models".into()));
    let mut wordings: Vec<String> = args.iter().skip(2).cloned().collect();
    if wordings.is_empty() {
        wordings = vec![
            "place it on the {side} side".into(),
            "place it at the {zone} side".into(),
        ];
    }
    let enc = Encoder::from_cache()?;
    let place = SkillPolicy::load(&dir.join("place-film.safetensors"))?;
    for w in &wordings {
        let mut line = format!("{w:34}");
        let (mut ok_all, mut all) = (0, 0);
        for z in ZONES.iter().filter(|z| **z != Zone::Middle) {
            let text = w.replace("{zone}", z.name()).replace("{side}", z.side());
            let task = Task::PlaceAt(*z);
            let cond = place.condition(&task, &text, |t: &str| Ok(enc.embed(t)?))?;
            let mut ok = 0;
            for seed in 0..n {
                let s = scene(1_000 + seed, Colours::Training);
                let mut world = World::new(SimConfig::default(), &s)?;
                let x = sayzen_sim::scene::blocks(&s)[0].clone();
                sayzen_sim::experts::run(&mut world, &mut Expert::new(Task::Pick(x.clone())));
                if world.held() != Some(x.as_str()) {
                    continue;
                }
                drive(&place, &mut world, &cond, 60, &mut |_| {})?;
                let done = task.goal(&x).holds(&world.state(Header::new("zones")));
                ok += done as u32;
                all += 1;
                ok_all += done as u32;
            }
            line.push_str(&format!(" {}:{ok}", z.name()));
        }
        println!("{line}  total {ok_all}/{all}");
    }
    Ok(())
}
