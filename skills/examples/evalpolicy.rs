//! Closed-loop success of a trained policy under each action decoding:
//! `cargo run --release -p sayzen-skills --example evalpolicy -- WEIGHTS [N] [training|held-out|distractor]`.
use sayzen_skills::data::{Colours, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::runner::{rollout, Decode, SkillPolicy};
fn main() -> candle_core::Result<()> {
    let path = std::env::args().nth(1).expect("weights");
    let n: u64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(50);
    let colours = match std::env::args().nth(3).as_deref() {
        None | Some("training") => Colours::Training,
        Some("held-out") => Colours::HeldOut,
        Some("distractor") => Colours::Distractor,
        Some(other) => panic!("unknown scenes `{other}` (training, held-out, distractor)"),
    };
    let skill = if path.contains("place") {
        Skill::Place
    } else {
        Skill::Pick
    };
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    let mut embed = |t: &str| {
        enc.embed(t)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))
    };
    for decode in [Decode::Argmax, Decode::Mean] {
        let mut pol = SkillPolicy::load(std::path::Path::new(&path))?;
        pol.decode = decode;
        let (mut ok, mut all) = (0, 0);
        for seed in 0..n {
            if let Some(r) = rollout(&pol, &mut embed, (1 << 40) + seed, skill, colours, 60)? {
                all += 1;
                ok += r.success as u32;
            }
        }
        println!("{decode:?}: {ok}/{all}");
    }
    Ok(())
}
