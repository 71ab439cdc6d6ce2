//! The world's determinism, clipping, refusals, suction and camera.

use super::*;
use crate::experts::{run, Expert, Task};
use crate::Predicate;

fn scene() -> SceneSpec {
    SceneSpec {
        objects: vec!["red block".into(), "blue block".into(), "green bowl".into()],
        seed: 3,
        poses: None,
    }
}

fn wiggle(i: u64) -> Action {
    let s = (i as f64 * 0.37).sin();
    Action {
        dx: 0.03 * s,
        dy: -0.02 * (i as f64 * 0.11).cos(),
        dz: if i % 20 < 10 { -0.02 } else { 0.02 },
        dyaw: 0.1 * s,
        suction: i % 30 > 12,
        ..Default::default()
    }
}

#[test]
fn same_spec_and_actions_give_identical_states() {
    let run_once = || {
        let mut w = World::new(SimConfig::without_camera(), &scene()).unwrap();
        let mut hashes = Vec::new();
        for i in 0..60 {
            w.step(&wiggle(i));
            hashes.push(w.state_hash());
        }
        hashes
    };
    let a = run_once();
    assert_eq!(a, run_once());
    // And the hash does see motion.
    assert_ne!(a[0], a[59]);
    // A reset to the same spec on a used world gives the same start as a new world.
    let mut w = World::new(SimConfig::without_camera(), &scene()).unwrap();
    for i in 0..10 {
        w.step(&wiggle(i));
    }
    w.reset(&scene()).unwrap();
    let fresh = World::new(SimConfig::without_camera(), &scene()).unwrap();
    assert_eq!(w.state_hash(), fresh.state_hash());
}

#[test]
fn unreachable_and_absurd_actions_are_clipped_not_panics() {
    let mut w = World::new(SimConfig::without_camera(), &scene()).unwrap();
    for v in [1e9, -1e9, f64::NAN, f64::INFINITY, 0.5] {
        for _ in 0..5 {
            w.step(&Action {
                dx: v,
                dy: -v,
                dz: v,
                dyaw: v,
                suction: true,
                ..Default::default()
            });
        }
    }
    let p = w.world_from_tool().translation.vector;
    for (axis, [lo, hi]) in WORKSPACE.iter().enumerate() {
        assert!(
            p[axis] >= lo - 0.05 && p[axis] <= hi + 0.05,
            "axis {axis}: {}",
            p[axis]
        );
    }
    assert!(w.joints().iter().all(|q| q.is_finite()));
}

#[test]
fn bad_scenes_are_refused_and_change_nothing() {
    let mut w = World::new(SimConfig::without_camera(), &scene()).unwrap();
    let before = w.state_hash();
    for bad in [
        vec![],
        vec!["teal block".to_string()],
        vec!["red block".into(), "red block".into()],
    ] {
        assert!(w
            .reset(&SceneSpec {
                objects: bad,
                seed: 0,
                poses: None
            })
            .is_err());
    }
    assert_eq!(w.state_hash(), before);
}

#[test]
fn suction_holds_only_from_the_top_face_and_lets_go() {
    let mut w = World::new(SimConfig::without_camera(), &scene()).unwrap();
    // Suction on in mid air holds nothing.
    w.step(&Action {
        suction: true,
        ..Default::default()
    });
    assert_eq!(w.held(), None);
    let (ticks, failure) = run(&mut w, &mut Expert::new(Task::Pick("red block".into())));
    assert_eq!(failure, None, "after {ticks} ticks");
    assert_eq!(w.held(), Some("red block"));
    let z_held = w.objects()[0].1.translation.vector.z;
    assert!(z_held > 0.08, "held block at z {z_held}");
    let (_, failure) = run(&mut w, &mut Expert::new(Task::PlaceIn("green bowl".into())));
    assert_eq!(failure, None);
    assert_eq!(w.held(), None);
    assert!(Predicate::parse("in(red block, green bowl)")
        .unwrap()
        .holds(&w.state(Header::new("t"))));
}

#[test]
fn the_camera_sees_the_table_and_the_objects() {
    let w = World::new(SimConfig::default(), &scene()).unwrap();
    let f = w.render().unwrap();
    assert_eq!(
        (f.width, f.height, f.rgb.len(), f.depth.len()),
        (64, 64, 64 * 64 * 3, 64 * 64)
    );
    let hit = f.depth.iter().filter(|d| **d > 0.0).count();
    assert!(hit > 64 * 64 / 2, "only {hit} pixels hit something");
    assert!(f
        .depth
        .iter()
        .all(|d| d.is_finite() && *d >= 0.0 && *d < 3.0));
    // Some pixels are strongly blue (the blue block) and some green (the bowl).
    let px = |i: usize| {
        [
            f.rgb[3 * i] as i32,
            f.rgb[3 * i + 1] as i32,
            f.rgb[3 * i + 2] as i32,
        ]
    };
    assert!((0..4096).any(|i| {
        let [r, g, b] = px(i);
        b > r + 60 && b > g + 40
    }));
    assert!((0..4096).any(|i| {
        let [r, g, b] = px(i);
        g > r + 50 && g > b + 40
    }));
}
