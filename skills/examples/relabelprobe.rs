//! Prints DAgger's relabelled samples beside what the policy did there, tick by tick:
//! `cargo run --release -p sayzen-skills --example relabelprobe -- WEIGHTS [SEEDS] [pick|place]`.
use sayzen_skills::data::{Colours, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::rollout::relabelled;
use sayzen_skills::runner::SkillPolicy;

fn main() -> candle_core::Result<()> {
    let arg = |i: usize| std::env::args().nth(i);
    let path = arg(1).unwrap_or_else(|| "models/pick-film.safetensors".into());
    let n: u64 = arg(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let skill = match arg(3).as_deref() {
        Some("place") => Skill::Place,
        _ => Skill::Pick,
    };
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    let embed = |t: &str| {
        enc.embed(t)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))
    };
    let pol = SkillPolicy::load(std::path::Path::new(&path))?;
    for seed in 0..n {
        let Some(ep) = relabelled(&pol, &embed, (1 << 36) + seed, skill, Colours::Training, 60)?
        else {
            continue;
        };
        let cond = pol.condition(&ep.task, &ep.samples[0].text, embed)?;
        println!(
            "seed {seed}: {} ({} samples)",
            ep.samples[0].text,
            ep.samples.len()
        );
        for (t, s) in ep.samples.iter().enumerate() {
            let (a, done) = pol.act(&s.obs, &cond)?;
            let p = s.obs.ee_pose.position;
            let l = &s.action;
            println!(
                "  {t:2} tip ({:+.3} {:+.3} {:.3}) label ({:+.3} {:+.3} {:+.3} {}{}) policy ({:+.3} {:+.3} {:+.3} {} {done:.2})",
                p[0], p[1], p[2], l.dx, l.dy, l.dz, l.suction as u8,
                if s.terminate { " T" } else { "" },
                a.dx, a.dy, a.dz, a.suction as u8
            );
        }
    }
    Ok(())
}
