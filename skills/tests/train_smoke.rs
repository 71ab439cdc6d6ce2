//! A few training steps on real demonstrations: the loss falls, and the same seed gives
//! the same weights, and gradient reaches every parameter.

use sayzen_sim::SimConfig;
use sayzen_skills::data::{demonstrate, Colours, Paraphraser, Skill, Variation};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::policy::{PolicyConfig, Variant};
use sayzen_skills::runner::SkillPolicy;
use sayzen_skills::train::{fresh, train, Dataset, TrainConfig};

fn dataset(episodes: u64) -> Dataset {
    let phrases = Paraphraser::new();
    let eps: Vec<_> = (0..episodes)
        .filter_map(|seed| {
            demonstrate(
                &SimConfig::default(),
                seed,
                Skill::Pick,
                Colours::Training,
                &phrases,
                200,
                Variation::default(),
            )
        })
        .collect();
    assert!(eps.iter().filter(|e| e.success).count() as u64 >= episodes * 9 / 10);
    let mut data = Dataset::from_episodes(&eps, 64);
    let enc = Encoder::from_cache().unwrap();
    data.embeddings = data.texts.iter().map(|t| enc.embed(t).unwrap()).collect();
    data
}

/// The weights' bits after three steps of `tc` from seed 3.
fn three_steps(cfg: &PolicyConfig, tc: &TrainConfig, data: &Dataset) -> Vec<u32> {
    let (policy, params) = fresh(cfg, 3).unwrap();
    let short = TrainConfig {
        steps: 3,
        ..tc.clone()
    };
    train(&policy, params.vars(), data, &short, |_| {}).unwrap();
    params
        .vars()
        .iter()
        .flat_map(|v| v.flatten_all().unwrap().to_vec1::<f32>().unwrap())
        .map(f32::to_bits)
        .collect()
}

#[test]
fn a_few_steps_lower_the_loss_and_are_reproducible() {
    let data = dataset(12);
    assert!(data.len() > 50, "{} samples", data.len());
    assert!(data.terminate.iter().any(|t| *t));
    let cfg = PolicyConfig::new(Variant::Film);
    let tc = TrainConfig {
        steps: 40,
        batch: 16,
        lr: 2e-3,
        ..Default::default()
    };
    let (policy, params) = fresh(&cfg, 7).unwrap();
    let curve = train(&policy, params.vars(), &data, &tc, |_| {}).unwrap();
    let mean = |s: &[sayzen_skills::train::LossPoint]| {
        s.iter().map(|p| p.total).sum::<f32>() / s.len() as f32
    };
    let (first, last) = (mean(&curve[..5]), mean(&curve[curve.len() - 5..]));
    assert!(last < 0.8 * first, "loss {first} -> {last}");

    // The same seed, the same steps: the same weights, bit for bit.
    assert_eq!(three_steps(&cfg, &tc, &data), three_steps(&cfg, &tc, &data));
}

#[test]
fn a_sharded_batch_trains_as_the_whole_one_does_and_is_reproducible() {
    let data = dataset(12);
    let cfg = PolicyConfig::new(Variant::Film);
    let tc = TrainConfig {
        steps: 40,
        batch: 16,
        lr: 2e-3,
        shards: 2,
        ..Default::default()
    };
    let mean = |s: &[sayzen_skills::train::LossPoint]| {
        s.iter().map(|p| p.total).sum::<f32>() / s.len() as f32
    };
    let (policy, params) = fresh(&cfg, 7).unwrap();
    let curve = train(&policy, params.vars(), &data, &tc, |_| {}).unwrap();
    assert_eq!(curve.len(), 40);
    let (first, last) = (mean(&curve[..5]), mean(&curve[curve.len() - 5..]));
    assert!(last < 0.8 * first, "loss {first} -> {last}");
    // The first step's loss is the whole batch's, the mean of its two halves'.
    let (policy1, params1) = fresh(&cfg, 7).unwrap();
    let one = TrainConfig {
        steps: 1,
        shards: 1,
        ..tc.clone()
    };
    let whole = train(&policy1, params1.vars(), &data, &one, |_| {}).unwrap();
    let rel = (whole[0].action - curve[0].action).abs() / whole[0].action;
    assert!(
        rel < 1e-4,
        "{} against {}",
        whole[0].action,
        curve[0].action
    );
    // Threads or not, the same seed gives the same weights, bit for bit.
    assert_eq!(three_steps(&cfg, &tc, &data), three_steps(&cfg, &tc, &data));
}

#[test]
fn every_variant_builds_and_runs() {
    let data = dataset(2);
    for cfg in [
        PolicyConfig::new(Variant::Film),
        PolicyConfig::new(Variant::Film).with_words(true),
        PolicyConfig::new(Variant::Film)
            .with_words(true)
            .with_colour_map(true),
        PolicyConfig::new(Variant::Film)
            .with_words(true)
            .with_colour_map(true)
            .with_kind_map(true),
        PolicyConfig::new(Variant::Film)
            .with_words(true)
            .with_colour_map(true)
            .with_colour_in_map_only(true)
            .with_refine(true),
        PolicyConfig::new(Variant::Xattn),
        PolicyConfig::new(Variant::Tokens),
        PolicyConfig::new(Variant::Onehot),
    ] {
        let v = cfg.variant;
        let (policy, params) = fresh(&cfg, 1).unwrap();
        assert!(params.count() > 10_000);
        let idx: Vec<usize> = (0..4).collect();
        let b = data.batch(&idx, &cfg, &candle_core::Device::Cpu).unwrap();
        assert_eq!(b.cond.dims(), &[4, cfg.cond_dim]);
        let logits = policy.forward(&b.image, &b.proprio, &b.cond).unwrap();
        assert_eq!(logits.dims(), &[4, cfg.outputs()]);
        // Every parameter gets gradient. (A fused softmax without a backward pass once cut
        // the whole image path off, silently: the loss still fell, through the MLP alone.)
        let l = sayzen_skills::policy::loss(&logits, &b.targets).unwrap();
        let grads = l.total.backward().unwrap();
        for (name, var) in params.named() {
            let g = grads
                .get(var.as_tensor())
                .unwrap_or_else(|| panic!("{}: no gradient reaches {name}", v.name()));
            let norm = g
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(norm.is_finite(), "{}: {name} gradient {norm}", v.name());
        }
        let d = sayzen_skills::policy::Policy::decode(&logits).unwrap();
        assert_eq!(d.len(), 4);
        assert!(d.iter().all(|x| (0.0..=1.0).contains(&x.suction)));
    }
}

#[test]
fn a_trained_network_built_again_computes_what_its_saved_file_loads() {
    // The keypoint sharpness is fixed when a network is built (`Policy::new`): the
    // network that trained keeps its starting one while training moves the parameter
    // under it. What the recipe evaluates, rolls out for the values and saves is the
    // network built again from the trained parameters (`SkillPolicy::from_params`), and
    // that must be what the file loads, bit for bit. Until the twenty-second session
    // the recipe evaluated the network that trained, and its figures and its value
    // networks' labels were of another network than the skill actors ran.
    let data = dataset(2);
    let cfg = PolicyConfig::new(Variant::Film)
        .with_words(true)
        .with_colour_map(true)
        .with_colour_in_map_only(true)
        .with_refine(true);
    let (policy, params) = fresh(&cfg, 5).unwrap();
    let tc = TrainConfig {
        steps: 10,
        batch: 8,
        lr: 1e-2,
        ..Default::default()
    };
    train(&policy, params.vars(), &data, &tc, |_| {}).unwrap();
    let moved = params
        .named()
        .find(|(n, _)| *n == "keypoint_temperature")
        .map(|(_, v)| {
            let t = v.as_tensor().abs().unwrap().sum_all().unwrap();
            t.to_scalar::<f32>().unwrap()
        })
        .expect("a keypoint temperature");
    assert!(
        moved > 0.0,
        "training left the keypoint temperature at its start"
    );
    let dir = std::env::temp_dir().join(format!("sayzen-saved-net-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (weights, config) = (
        dir.join("pick-film.safetensors"),
        dir.join("pick-film.json"),
    );
    sayzen_skills::pipeline::artifacts::write_network(
        &params,
        Skill::Pick,
        &cfg,
        &weights,
        &config,
    )
    .unwrap();
    let loaded = SkillPolicy::load_network(&weights).unwrap();
    let rebuilt = SkillPolicy::from_params(&cfg, &params).unwrap();
    let idx: Vec<usize> = (0..6).collect();
    let b = data.batch(&idx, &cfg, &candle_core::Device::Cpu).unwrap();
    let bits = |p: &sayzen_skills::policy::Policy| -> Vec<u32> {
        let (logits, kp) = p
            .forward_with_keypoints(&b.image, &b.proprio, &b.cond)
            .unwrap();
        let mut v: Vec<f32> = logits.flatten_all().unwrap().to_vec1().unwrap();
        v.extend(kp.position.flatten_all().unwrap().to_vec1::<f32>().unwrap());
        v.extend(kp.best().flatten_all().unwrap().to_vec1::<f32>().unwrap());
        v.into_iter().map(f32::to_bits).collect()
    };
    let (a, b) = (bits(rebuilt.network()), bits(&loaded));
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert_eq!(
        differ,
        0,
        "the loaded network computes {differ} of {} outputs otherwise",
        a.len()
    );
    std::fs::remove_dir_all(&dir).ok();
}
