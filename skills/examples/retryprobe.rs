//! Experiment: how a failed skill's retries start. N episodes of a split, up to three
//! tries; between tries the arm backs off straight up (what the skill actor does), or
//! then travels to the home pose, or to the home pose moved by a fixed offset per try.
//! `retryprobe WEIGHTS N SPLIT SKILL`
use rand::SeedableRng;
use sayzen_schemas::{Action, Header};
use sayzen_sim::SimConfig;
use sayzen_skills::data::{self, Colours, Paraphraser, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::goal::{back_off, BACK_OFF_TICKS};
use sayzen_skills::pipeline::EVAL_SEED;
use sayzen_skills::rollout::drive;
use sayzen_skills::runner::SkillPolicy;

fn travel(world: &mut sayzen_sim::World, to: [f64; 2]) {
    for _ in 0..20 {
        let p = world.observe(Header::new("r")).ee_pose.position;
        let (dx, dy) = (to[0] - p[0], to[1] - p[1]);
        if dx.abs() < 0.005 && dy.abs() < 0.005 {
            break;
        }
        let held = world.held().is_some();
        world.step(&Action {
            dx: dx.clamp(-0.05, 0.05),
            dy: dy.clamp(-0.05, 0.05),
            suction: held,
            ..Default::default()
        });
    }
}

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let pol = SkillPolicy::load(std::path::Path::new(&a[1]))?;
    let n: u64 = a[2].parse()?;
    let colours = Colours::parse(&a[3]).expect("split");
    let skill = Skill::from_name(&a[4]).expect("skill");
    let enc = Encoder::from_cache()?;
    let modes = ["up", "home", "offset"];
    let mut ok = [[0u32; 3]; 3];
    let mut runs = 0;
    for seed in 0..n {
        let seed = EVAL_SEED + seed;
        for (m, mode) in modes.iter().enumerate() {
            let mut rng =
                rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
            let Some((mut world, x, task)) =
                data::start(&SimConfig::default(), seed, skill, colours, &mut rng)
            else {
                continue;
            };
            let text = Paraphraser::new().draw(&task, &mut rng);
            if m == 0 {
                runs += 1;
            }
            let cond = pol.condition(&task, &text, |t: &str| Ok(enc.embed(t)?))?;
            for t in 0..3 {
                if t > 0 {
                    for _ in 0..BACK_OFF_TICKS {
                        match back_off(&world.observe(Header::new("r"))) {
                            Some(a) => world.step(&a),
                            None => break,
                        }
                    }
                    let h = sayzen_sim::HOME;
                    match *mode {
                        "home" => travel(&mut world, [h[0], h[1]]),
                        "offset" => {
                            let off = [[0.08, 0.0], [-0.08, 0.0]][t - 1];
                            travel(&mut world, [h[0] + off[0], h[1] + off[1]])
                        }
                        _ => {}
                    }
                }
                drive(&pol, &mut world, &cond, 60, &mut |_| {})?;
                if task.goal(&x).holds(&world.state(Header::new("r"))) {
                    for n in ok[m].iter_mut().skip(t) {
                        *n += 1;
                    }
                    break;
                }
            }
        }
    }
    for (m, mode) in modes.iter().enumerate() {
        println!(
            "{mode:7} {runs} episodes: after 1/2/3 tries {} {} {}",
            ok[m][0], ok[m][1], ok[m][2]
        );
    }
    Ok(())
}
