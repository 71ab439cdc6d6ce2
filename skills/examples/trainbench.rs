use sayzen_sim::SimConfig;
use sayzen_skills::data::{demonstrate, Colours, Paraphraser, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::policy::{PolicyConfig, Variant};
use sayzen_skills::train::{fresh, train, Dataset, TrainConfig};
use std::time::Instant;
fn main() -> candle_core::Result<()> {
    let phrases = Paraphraser::new();
    let cfg = SimConfig::default();
    let eps: Vec<_> = (0..200)
        .filter_map(|s| {
            demonstrate(
                &cfg,
                s,
                Skill::Pick,
                Colours::Training,
                &phrases,
                60,
                Default::default(),
            )
        })
        .collect();
    let mut data = Dataset::from_episodes(&eps, 64);
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    data.embeddings = data.texts.iter().map(|t| enc.embed(t).unwrap()).collect();
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    // The plain film network as the baseline, then the one with the object's words, then
    // that with the colour map, then with the kind map too, then the colour map with the
    // colour word kept out of the trunk (run 33's) and that with the finer keypoint on a
    // crop, on the same data in the same process.
    for (words, maps, only, refine) in [
        (false, [false; 2], false, false),
        (true, [false; 2], false, false),
        (true, [true, false], false, false),
        (true, [true; 2], false, false),
        (true, [true, false], true, false),
        (true, [true, false], true, true),
    ]
    .into_iter()
    // `TRAINBENCH_SHIPPED=1`: the last (the shipped network) alone, to profile it.
    .skip(if std::env::var_os("TRAINBENCH_SHIPPED").is_some() {
        5
    } else {
        0
    }) {
        let pcfg = PolicyConfig::new(Variant::Film)
            .with_words(words)
            .with_colour_map(maps[0])
            .with_kind_map(maps[1])
            .with_colour_in_map_only(only)
            .with_refine(refine);
        println!(
            "film, object words {words}, colour map {}, kind map {}, colour in the map only {only}, finer keypoint {refine}",
            maps[0], maps[1]
        );
        // `TRAINBENCH_SHARDS=1,2,1,2`: the same training with each batch in that many
        // shards (`TrainConfig::shards`), taking turns in this process.
        let shards: Vec<usize> = std::env::var("TRAINBENCH_SHARDS")
            .ok()
            .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect())
            .unwrap_or_else(|| vec![1]);
        for n in shards {
            println!("shards {n}");
            run(&pcfg, &data, steps, n)?;
        }
    }
    Ok(())
}

fn run(
    pcfg: &PolicyConfig,
    data: &Dataset,
    steps: usize,
    shards: usize,
) -> candle_core::Result<()> {
    let (pol, params) = fresh(pcfg, 1)?;
    let tc = TrainConfig {
        steps,
        shards,
        ..Default::default()
    };
    let mut last = Instant::now();
    let t0 = Instant::now();
    train(&pol, params.vars(), data, &tc, |p| {
        if p.step % 10 == 9 {
            println!(
                "step {} {:?}/step loss {:.3} action {:.3} kp {:.4}",
                p.step,
                last.elapsed() / 10,
                p.total,
                p.action,
                p.keypoint
            );
            last = Instant::now();
        }
    })?;
    println!("total {:?}", t0.elapsed());
    Ok(())
}
