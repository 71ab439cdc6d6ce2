//! Closed-loop success of a trained policy under each action decoding, split by whether
//! the instruction was the skill's own text or one of the frozen paraphrases (the
//! rollouts draw one half the time):
//! `cargo run --release -p sayzen-skills --example evalpolicy -- WEIGHTS [N] [training|held-out|distractor] [pick|place] [mean]`.
//! The skill defaults to the one the weights' name says (a shared network's `all-…`:
//! pick); `mean` runs the expected-value decoding only.
use sayzen_skills::data::{Colours, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::rollout::rollout;
use sayzen_skills::runner::{Decode, SkillPolicy};
fn main() -> candle_core::Result<()> {
    let arg = |i: usize| std::env::args().nth(i);
    let Some(path) = arg(1) else {
        eprintln!(
            "usage: evalpolicy WEIGHTS [N] [training|held-out|distractor] [pick|place] [mean]"
        );
        std::process::exit(2);
    };
    let n: u64 = arg(2).and_then(|s| s.parse().ok()).unwrap_or(50);
    let scenes = arg(3).unwrap_or_else(|| "training".into());
    let Some(colours) = Colours::parse(&scenes) else {
        eprintln!("unknown scenes `{scenes}` (training, held-out, distractor)");
        std::process::exit(2);
    };
    let skill = match arg(4).and_then(|s| Skill::from_name(&s)) {
        Some(skill) => skill,
        None if path.contains("place") => Skill::Place,
        None => Skill::Pick,
    };
    let decodes: &[Decode] = match arg(5).as_deref() {
        Some("mean") => &[Decode::Mean],
        _ => &[Decode::Argmax, Decode::Mean],
    };
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    let mut embed = |t: &str| {
        enc.embed(t)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))
    };
    for &decode in decodes {
        let mut pol = SkillPolicy::load(std::path::Path::new(&path))?;
        pol.decode = decode;
        // (successes, episodes): the skill's own text, a paraphrase.
        let mut by = [(0u32, 0u32); 2];
        for seed in 0..n {
            if let Some(r) = rollout(&pol, &mut embed, (1 << 40) + seed, skill, colours, 60)? {
                let b = &mut by[r.paraphrased as usize];
                b.1 += 1;
                b.0 += r.success as u32;
            }
        }
        let [own, para] = by;
        println!(
            "{decode:?}: {}/{} (its own text {}/{}, a paraphrase {}/{})",
            own.0 + para.0,
            own.1 + para.1,
            own.0,
            own.1,
            para.0,
            para.1
        );
    }
    Ok(())
}
