//! The value stage on the shipped pick policy, at a few situations: it writes a value
//! network beside the policy and measures it on all three kinds of fresh situations,
//! the same-colour distractor scenes among them (where the planner met its false
//! refusals), into the report.

use sayzen_skills::data::Skill;
use sayzen_skills::encoder::Encoder;
use sayzen_skills::pipeline::{self, TrainSpec};
use sayzen_skills::policy::Variant;

#[test]
fn the_value_stage_measures_beside_same_colour_distractors_too() {
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let dir = std::env::temp_dir().join(format!("sayzen-value-stage-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for f in [
        "pick-film.safetensors",
        "pick-film.json",
        "pick-film.report.json",
    ] {
        std::fs::copy(models.join(f), dir.join(f)).unwrap();
    }
    let mut spec = TrainSpec::new(Skill::Pick, Variant::Film, 0);
    spec.value_situations = 10;
    spec.value_eval = 6;
    spec.value_train.steps = 2;
    spec.value_train.batch = 8;
    let encoder = Encoder::from_cache().unwrap();
    let values =
        pipeline::retrain_values(&spec, &[Skill::Pick], &encoder, &dir, &mut |_, _, _| {}).unwrap();
    let v = &values[0];
    assert!(v.samples > 0 && v.situations > 0, "{} samples", v.samples);
    for (name, q) in [
        ("training", &v.training),
        ("held out", &v.held_out),
        ("distractor", &v.distractor),
    ] {
        assert!(q.situations > 0, "no {name} situations measured");
        assert!(q.feasible <= q.situations, "{name}");
        assert!((0.0..=1.0).contains(&q.ece), "{name}: ECE {}", q.ece);
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pick-film.report.json")).unwrap())
            .unwrap();
    assert_eq!(
        report["value"]["distractor"]["situations"], v.distractor.situations,
        "the report's value section is the new one"
    );
    assert!(dir.join("pick-film-value.safetensors").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_sharded_value_batch_trains_as_the_whole_one_does() {
    use sayzen_skills::condition::condition;
    use sayzen_skills::data::Colours;
    use sayzen_skills::params::Params;
    use sayzen_skills::policy::Policy;
    use sayzen_skills::runner::SkillPolicy;
    use sayzen_skills::train::TrainConfig;
    use sayzen_skills::value;

    let weights =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/pick-film.safetensors");
    let policy = SkillPolicy::load(&weights).unwrap();
    let encoder = Encoder::from_cache().unwrap();
    let embed = |t: &str| Ok(encoder.embed(t)?);
    let mut data = Vec::new();
    for seed in 0..6 {
        data.extend(
            value::samples(&policy, &embed, seed, Skill::Pick, Colours::Training, 40).unwrap(),
        );
    }
    assert!(data.len() >= 8, "{} samples", data.len());
    let cfg = policy.config().value();
    let conds: Vec<Vec<f32>> = data
        .iter()
        .map(|s| condition(&cfg, &s.task, &s.text, |t| Ok(encoder.embed(t)?)).unwrap())
        .collect();
    let (_, policy_params) = SkillPolicy::load_with_params(&weights).unwrap();
    let curve = |shards: usize, steps: usize| {
        let mut params = Params::warm(3, &policy_params);
        let net = Policy::new(&cfg, &mut params).unwrap();
        let tc = TrainConfig {
            steps,
            batch: 8,
            lr: 5e-4,
            shards,
            ..Default::default()
        };
        value::train_value(
            &net,
            params.vars(),
            &data,
            &|i| conds[i].clone(),
            &tc,
            &mut |_, _| {},
        )
        .unwrap()
    };
    // The first step's loss is the whole batch's, the mean of its two halves'; every
    // step is logged once.
    let (whole, halves) = (curve(1, 1), curve(2, 3));
    assert_eq!(halves.len(), 3);
    assert!(halves.iter().all(|l| l.is_finite()));
    assert!(
        (whole[0] - halves[0]).abs() < 1e-4 * whole[0].abs().max(1.0),
        "{} against {}",
        whole[0],
        halves[0]
    );
}
