//! Diagnostic: one pick episode of the recipe's evaluation, tick by tick: the tool's
//! position, the object keypoint's error from the block and its distance from the
//! same-colour bowl (pixels of the 64×64 image), and the action the policy takes:
//! `cargo run --release -p sayzen-skills --example hovertrace -- WEIGHTS SEED [training|held-out|distractor] [FIRST_SEED] [repaint|given]`
//! (`repaint`: the block's same-colour bowl painted in a colour no word names; `given`:
//! the object keypoint replaced by the block's true image position).
use sayzen_schemas::Header;
use sayzen_sim::experts::Task;
use sayzen_sim::SimConfig;
use sayzen_skills::data::{self, Colours, Paraphraser, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::runner::SkillPolicy;

fn main() -> candle_core::Result<()> {
    let arg = |i: usize| std::env::args().nth(i);
    let (Some(path), Some(seed)) = (arg(1), arg(2).and_then(|s| s.parse::<u64>().ok())) else {
        eprintln!("usage: hovertrace WEIGHTS SEED [training|held-out|distractor] [FIRST_SEED]");
        std::process::exit(2);
    };
    let colours = arg(3)
        .and_then(|s| Colours::parse(&s))
        .unwrap_or(Colours::Distractor);
    let first: u64 = arg(4)
        .and_then(|s| s.parse().ok())
        .unwrap_or(sayzen_skills::pipeline::EVAL_SEED);
    let seed = first + seed;
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    let pol = SkillPolicy::load(std::path::Path::new(&path))?;
    // As `rollout::rollout_to_end` starts an episode.
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(
        seed.wrapping_mul(0x9e37_79b9_7f4a_7c15),
    );
    let Some((mut world, x, task)) =
        data::start(&SimConfig::default(), seed, Skill::Pick, colours, &mut rng)
    else {
        eprintln!("no episode");
        std::process::exit(1);
    };
    let text = Paraphraser::new().draw(&task, &mut rng);
    let cond = pol.condition(&task, &text, |t: &str| {
        enc.embed(t)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))
    })?;
    let bowl = x.replace(" block", " bowl");
    if arg(5).as_deref() == Some("repaint") {
        // The same-colour bowl in a colour no word names: does the bowl's colour do it?
        let mut r = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        world.repaint(&bowl, data::unnamed_colour(&mut r));
    }
    println!(
        "\"{text}\" ({x}); scene: {:?}",
        world
            .objects()
            .iter()
            .map(|(o, _)| o.name.clone())
            .collect::<Vec<_>>()
    );
    let half = pol.config().side as f32 / 2.0;
    let px = |p: [f32; 2]| [(p[0] + 1.0) * half, (p[1] + 1.0) * half];
    for tick in 0..60 {
        let obs = world.observe(Header::new("trace"));
        let k = px(pol.keypoints(&obs, &cond)?.1);
        let t = data::target_in_image(&world, &task).map(px);
        let b = data::target_in_image(&world, &Task::Pick(bowl.clone())).map(px);
        let d =
            |a: Option<[f32; 2]>| a.map(|a| ((a[0] - k[0]).powi(2) + (a[1] - k[1]).powi(2)).sqrt());
        let tool = world.world_from_tool().translation.vector;
        let given = if arg(5).as_deref() == Some("given") {
            data::target_in_image(&world, &task)
        } else {
            None
        };
        let (a, done) = pol.act_given(&obs, &cond, given)?;
        println!(
            "{tick:2} tool ({:+.3}, {:+.3}, {:.3}) kp ({:.1}, {:.1}) block {:?} err {:.1} px, bowl {:.1} px; act ({:+.3}, {:+.3}, {:+.3}) suction {} done {done:.2}",
            tool.x, tool.y, tool.z, k[0], k[1], t.map(|t| [t[0].round(), t[1].round()]),
            d(t).unwrap_or(f32::NAN), d(b).unwrap_or(f32::NAN), a.dx, a.dy, a.dz, a.suction
        );
        if done > pol.terminate_threshold {
            break;
        }
        world.step(&a);
    }
    let at = |n: &str| {
        world
            .objects()
            .into_iter()
            .find(|(o, _)| o.name == n)
            .map(|(_, p)| (p.translation.x, p.translation.y))
    };
    let tool = world.world_from_tool().translation.vector;
    println!(
        "held: {:?}; tool ({:+.3}, {:+.3}), {x} at {:?}, {bowl} at {:?}",
        world.held(),
        tool.x,
        tool.y,
        at(&x),
        at(&bowl)
    );
    Ok(())
}
