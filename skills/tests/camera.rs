//! A policy file says which camera its images came from, and a sim with another camera
//! is refused rather than read wrong.

use sayzen_skills::data::Skill;
use sayzen_skills::pipeline::artifacts::write_network;
use sayzen_skills::policy::{PolicyConfig, Variant};
use sayzen_skills::runner::{camera_before_zoom, training_camera, PolicyFile, SkillPolicy};
use sayzen_skills::train::fresh;

fn written(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("sayzen-camera-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = PolicyConfig::new(Variant::Film);
    let (_, params) = fresh(&cfg, 1).unwrap();
    let weights = dir.join("pick-film.safetensors");
    write_network(
        &params,
        Skill::Pick,
        &cfg,
        &weights,
        &weights.with_extension("json"),
    )
    .unwrap();
    weights
}

#[test]
fn a_trained_policy_names_its_camera_and_accepts_only_that_one() {
    let weights = written("new");
    let text = std::fs::read_to_string(weights.with_extension("json")).unwrap();
    let file: PolicyFile = serde_json::from_str(&text).unwrap();
    assert_eq!(file.camera, Some(training_camera()));
    let policy = SkillPolicy::load(&weights).unwrap();
    assert_eq!(policy.check_camera(Some(&training_camera())), Ok(()));
    let mut wider = training_camera();
    wider.fov_y_deg += 5.0;
    let err = policy.check_camera(Some(&wider)).unwrap_err().to_string();
    let want = format!(
        "the sim renders 64×64 px, {}° field of view",
        wider.fov_y_deg
    );
    assert!(err.contains(&want), "{err}");
    assert!(policy
        .check_camera(None)
        .unwrap_err()
        .to_string()
        .contains("no camera"));
}

#[test]
fn a_policy_file_from_before_the_field_is_read_as_the_old_camera() {
    let weights = written("old");
    let json = weights.with_extension("json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("camera");
    std::fs::write(&json, v.to_string()).unwrap();
    let policy = SkillPolicy::load(&weights).unwrap();
    assert_eq!(policy.camera(), &camera_before_zoom());
    assert_ne!(camera_before_zoom(), training_camera());
    let err = policy
        .check_camera(Some(&training_camera()))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("trained on a camera of 64×64 px, 55°"),
        "{err}"
    );
}
