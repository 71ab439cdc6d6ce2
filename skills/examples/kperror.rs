//! Diagnostic: how far the policy's object keypoint is from the object's true image
//! position, by how close the tool is to it, on the expert's states and in closed loop
//! (the finer keypoint on a crop where the network has one, `PolicyConfig::refine`).
//!
//! `cargo run --release -p sayzen-skills --example kperror -- WEIGHTS [EPISODES] [PNG_DIR|-] [training|held-out|distractor] [coarse]`
//! (held-out and distractor scenes pick the block [`data::task_of`] would).
use sayzen_schemas::Header;
use sayzen_sim::experts::{Expert, Step, Task};
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::{self, Colours, Paraphraser};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::runner::SkillPolicy;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pol = SkillPolicy::load(std::path::Path::new(&args[1])).unwrap();
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let png = args.get(3).filter(|d| *d != "-").cloned();
    let colours = args
        .get(4)
        .map(|c| Colours::parse(c).expect("training, held-out or distractor"))
        .unwrap_or(Colours::Training);
    // `coarse`: the trunk's keypoint even where the network has a finer one.
    let coarse = args.get(5).is_some_and(|a| a == "coarse");
    let enc = Encoder::from_cache().unwrap();
    let half = pol.config().side as f32 / 2.0;
    // buckets: tool-object xy distance >10 cm, 3–10 cm, < 3 cm; expert / policy driving
    let mut errs: [[Vec<f32>; 3]; 2] = Default::default();
    for seed in 0..n {
        for (mode, list) in errs.iter_mut().enumerate() {
            let scene = data::scene((1 << 41) + seed, colours);
            let blocks = sayzen_sim::scene::blocks(&scene);
            let x = if colours == Colours::Training {
                blocks[seed as usize % blocks.len()].clone()
            } else {
                let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
                data::task_of(&scene, data::Skill::Pick, &mut rng).0
            };
            let task = Task::Pick(x.clone());
            let mut world = World::new(SimConfig::default(), &scene).unwrap();
            let text = Paraphraser::new().all(&task)[0].clone();
            let cond = pol
                .condition(&task, &text, |t: &str| Ok(enc.embed(t)?))
                .unwrap();
            let mut expert = Expert::new(task.clone());
            let mut episode = Vec::new();
            for tick in 0..60 {
                let obs = world.observe(Header::new("kp"));
                let Some(t) = data::target_in_image(&world, &task) else {
                    break;
                };
                let (trunk, best) = pol.keypoints(&obs, &cond).unwrap();
                let k = if coarse { trunk } else { best };
                let e = ((k[0] - t[0]).powi(2) + (k[1] - t[1]).powi(2)).sqrt() * half;
                let d = tool_distance(&world, &x);
                let b = if d > 0.10 {
                    0
                } else if d > 0.03 {
                    1
                } else {
                    2
                };
                list[b].push(e);
                episode.push(e);
                if let (Some(dir), true) = (&png, mode == 0 && e > 5.0 && tick % 3 == 0) {
                    let path =
                        format!("{dir}/s{seed}_t{tick:02}_d{:.0}cm_e{e:.1}px.png", d * 100.0);
                    save_marked(&world, &path, [t, k], half);
                }
                let a = if mode == 0 {
                    match expert.act(&world.state(Header::new("kp"))) {
                        Step::Act(a) => a,
                        _ => break,
                    }
                } else {
                    let (a, done) = pol.act(&obs, &cond).unwrap();
                    if done > 0.5 {
                        break;
                    }
                    a
                };
                world.step(&a);
            }
            // One line per expert-driven episode on stderr: its object and median error.
            if mode == 0 && !episode.is_empty() {
                episode.sort_by(|a, b| a.total_cmp(b));
                let objects = scene.objects.join(", ");
                eprintln!(
                    "{seed} {x}: median {:.1} px [{objects}]",
                    episode[episode.len() / 2]
                );
            }
        }
    }
    for (mode, name) in ["expert", "policy"].iter().enumerate() {
        for (b, bn) in [">10cm", "3-10cm", "<3cm"].iter().enumerate() {
            let mut v = errs[mode][b].clone();
            v.sort_by(|a, b| a.partial_cmp(b).unwrap());
            if v.is_empty() {
                continue;
            }
            let q = |f: f32| v[((v.len() - 1) as f32 * f) as usize];
            println!(
                "{name} {bn}: n={} median {:.2} px, p90 {:.2}, max {:.2}",
                v.len(),
                q(0.5),
                q(0.9),
                q(1.0)
            );
        }
    }
}

/// The camera's image of `world` with the true position (white) and the estimate (black)
/// marked, as a PNG at `path`; `half` is half the image side in pixels.
fn save_marked(world: &World, path: &str, [t, k]: [[f32; 2]; 2], half: f32) {
    let fr = world.render().unwrap();
    let mut rgb = fr.rgb.clone();
    let s = fr.width as i32;
    for (p, col) in [(t, [255u8, 255, 255]), (k, [0u8, 0, 0])] {
        let px = ((p[0] + 1.0) * half) as i32;
        let py = ((p[1] + 1.0) * half) as i32;
        if px >= 0 && py >= 0 && px < s && py < s {
            let i = (py * s + px) as usize * 3;
            rgb[i..i + 3].copy_from_slice(&col);
        }
    }
    let f = std::fs::File::create(path).unwrap();
    let mut en = png::Encoder::new(f, fr.width, fr.height);
    en.set_color(png::ColorType::Rgb);
    en.set_depth(png::BitDepth::Eight);
    en.write_header().unwrap().write_image_data(&rgb).unwrap();
}

/// The cup's distance from object `x` across the table (x and y), metres.
fn tool_distance(world: &World, x: &str) -> f64 {
    let tool = world.world_from_tool().translation.vector;
    let (_, pose) = world
        .objects()
        .into_iter()
        .find(|(o, _)| o.name == x)
        .unwrap();
    ((tool.x - pose.translation.x).powi(2) + (tool.y - pose.translation.y).powi(2)).sqrt()
}
