//! Latency at batch 1 of what a skill does every control tick (the policy step) and
//! once per goal (the instruction embedding), p50 / p99, beside their baselines in the
//! same process: the bare network forward for the step, the cached lookup for the
//! embedding. `RAYON_NUM_THREADS=1` (candle's thread count) measures one core.
//!
//! `cargo bench -p sayzen-skills --bench latency`

use std::time::Instant;

use sayzen_schemas::Header;
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::{scene, Colours};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::policy::{PolicyConfig, Variant};
use sayzen_skills::runner::SkillPolicy;
use sayzen_skills::train::fresh;
use sayzen_skills::value::ValueNet;

fn percentiles(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() as f64 - 1.0) * q).round() as usize];
    (at(0.5), at(0.99))
}

fn time(n: usize, mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..n / 10 {
        f();
    }
    let v = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    percentiles(v)
}

fn main() {
    let threads = candle_core::utils::get_num_threads();
    let world = World::new(SimConfig::default(), &scene(1, Colours::Training)).expect("scene");
    let obs = world.observe(Header::new("bench"));
    let encoder = Encoder::from_cache().expect("run `sayzen models fetch` first");
    let text = "pick up the blue block";
    println!("candle threads: {threads}");
    println!("| what | p50 ms | p99 ms |");
    println!("|---|---|---|");
    let film = PolicyConfig::new(Variant::Film);
    for cfg in [
        film.clone()
            .with_words(true)
            .with_colour_map(true)
            .with_colour_in_map_only(true)
            .with_refine(true),
        film.clone()
            .with_words(true)
            .with_colour_map(true)
            .with_kind_map(true),
        film.clone().with_words(true).with_colour_map(true),
        film.clone().with_words(true),
        film.clone(),
        PolicyConfig::new(Variant::Xattn),
        PolicyConfig::new(Variant::Tokens),
        PolicyConfig::new(Variant::Onehot),
    ] {
        let name = match (cfg.words, cfg.colour_map, cfg.kind_map) {
            _ if cfg.refine => "film (object words, colour map, finer keypoint)".to_string(),
            (true, true, true) => "film (object words, colour and kind maps)".to_string(),
            (true, true, false) => "film (object words, colour map)".to_string(),
            (true, false, _) => "film (object words)".to_string(),
            _ => cfg.variant.name().to_string(),
        };
        let (net, _) = fresh(&cfg, 0).expect("net");
        let policy = SkillPolicy::new(net);
        let task = sayzen_sim::experts::Task::Pick("blue block".into());
        let embed = |t: &str| Ok(encoder.embed(t)?);
        let cond = policy.condition(&task, text, embed).expect("condition");
        let frame = sayzen_skills::features::frame(&obs, (64, 64)).expect("frame");
        let mut image = Vec::new();
        frame.push_image(&mut image);
        let dev = candle_core::Device::Cpu;
        let img = candle_core::Tensor::from_vec(image, (1, 4, 64, 64), &dev).expect("t");
        let pro = candle_core::Tensor::from_vec(frame.proprio.to_vec(), (1, 7), &dev).expect("t");
        let c = candle_core::Tensor::from_vec(cond.clone(), (1, cond.len()), &dev).expect("t");
        let (net2, _) = fresh(&cfg, 0).expect("net");
        let (b50, b99) = time(300, || {
            net2.forward(&img, &pro, &c).expect("forward");
        });
        let (p50, p99) = time(300, || {
            policy.act(&obs, &cond).expect("act");
        });
        println!("| {name} network forward (baseline) | {b50:.2} | {b99:.2} |");
        println!("| {name} policy step: observation in, action out | {p50:.2} | {p99:.2} |");
    }
    let words = film.with_words(true).value();
    let (vnet, _) = fresh(&words, 0).expect("net");
    let value = ValueNet::new(vnet);
    let task = sayzen_sim::experts::Task::Pick("blue block".into());
    let embed = |t: &str| Ok(encoder.embed(t)?);
    let cond = sayzen_skills::runner::condition(&words, &task, text, embed).expect("condition");
    for n in [1usize, 10] {
        let conds = vec![cond.clone(); n];
        let (v50, v99) = time(200, || {
            value.values_for(&obs, &conds).expect("value");
        });
        println!("| film value network (object words), {n} candidate(s) in one batch | {v50:.2} | {v99:.2} |");
    }
    let (c50, c99) = time(1000, || {
        encoder.embed(text).expect("embed");
    });
    let (e50, e99) = time(200, || {
        encoder.embed_uncached(text).expect("embed");
    });
    println!("| instruction embedding, cached (baseline) | {c50:.3} | {c99:.3} |");
    println!("| instruction embedding, MiniLM forward | {e50:.2} | {e99:.2} |");
}
