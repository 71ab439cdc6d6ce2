//! What the failed episodes of a trained policy look like at their end: what the cup
//! holds, how far it is from the object the goal names, and which object it is
//! nearest, so that a failure can be told apart as the wrong object (grounding), the
//! right one missed (precision) or a grasp that was never tried:
//! `cargo run --release -p sayzen-skills --example failures -- WEIGHTS [N] [training|held-out|distractor] [pick|place] [FIRST_SEED]`
//! (the episodes of the recipe's evaluation unless FIRST_SEED says otherwise).
use sayzen_schemas::WorldState;
use sayzen_sim::experts::Task;
use sayzen_skills::data::{Colours, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::rollout::rollout_to_end;
use sayzen_skills::runner::SkillPolicy;

/// The object the goal is about: the block to pick, or where a place puts it.
fn goal_object(task: &Task, block: &str) -> Option<String> {
    match task {
        Task::Pick(_) => Some(block.to_string()),
        Task::PlaceIn(y) | Task::PlaceOn(y) => Some(y.clone()),
        Task::PlaceAt(_) => None,
    }
}

/// Horizontal distance from the cup to `name` (metres), or `None` if it is not there.
fn xy_distance(end: &WorldState, name: &str) -> Option<f64> {
    let o = end.objects.iter().find(|o| o.name == name)?;
    let (a, b) = (end.ee_pose.position, o.pose.position);
    Some(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
}

fn main() -> candle_core::Result<()> {
    let arg = |i: usize| std::env::args().nth(i);
    let Some(path) = arg(1) else {
        eprintln!(
            "usage: failures WEIGHTS [N] [training|held-out|distractor] [pick|place] [FIRST_SEED]"
        );
        std::process::exit(2);
    };
    let n: u64 = arg(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let scenes = arg(3).unwrap_or_else(|| "training".into());
    let Some(colours) = Colours::parse(&scenes) else {
        eprintln!("unknown scenes `{scenes}` (training, held-out, distractor)");
        std::process::exit(2);
    };
    let skill = arg(4)
        .and_then(|s| Skill::from_name(&s))
        .unwrap_or(Skill::Pick);
    let first: u64 = arg(5)
        .and_then(|s| s.parse().ok())
        .unwrap_or(sayzen_skills::pipeline::EVAL_SEED);
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    let mut embed = |t: &str| {
        enc.embed(t)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))
    };
    let pol = SkillPolicy::load(std::path::Path::new(&path))?;
    let (mut runs, mut ok) = (0, 0);
    for seed in 0..n {
        let Some((r, end, task, block)) =
            rollout_to_end(&pol, &mut embed, first + seed, skill, colours, 60)?
        else {
            continue;
        };
        runs += 1;
        if r.success {
            ok += 1;
            continue;
        }
        let target = goal_object(&task, &block);
        let d = target.as_deref().and_then(|t| xy_distance(&end, t));
        let nearest = end
            .objects
            .iter()
            .filter(|o| Some(o.name.as_str()) != end.held.as_deref())
            .filter_map(|o| xy_distance(&end, &o.name).map(|d| (d, o.name.clone())))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        println!(
            "seed {seed}: \"{}\" ({}): held {}, cup z {:.3} m, {:.1} cm from {}, nearest {}, {} after {} ticks",
            r.text,
            task.text(),
            end.held.as_deref().unwrap_or("nothing"),
            end.ee_pose.position[2],
            d.unwrap_or(f64::NAN) * 100.0,
            target.as_deref().unwrap_or("a zone"),
            nearest
                .map(|(d, n)| format!("{n} at {:.1} cm", d * 100.0))
                .unwrap_or_default(),
            if r.terminated { "terminated" } else { "ran out" },
            r.ticks,
        );
    }
    println!("{ok}/{runs} succeeded");
    Ok(())
}
