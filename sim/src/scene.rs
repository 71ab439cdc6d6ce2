//! Objects by name ("blue block", "green bowl"), their colours, and seeded placement of an
//! episode's objects on the table.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::{ObjectKind, SceneSpec};

use crate::SimError;

pub use sayzen_schemas::vocab::{
    blocks, bowls, rgb, ObjectSpec, BLOCK_HALF, BOWL_BASE, BOWL_HEIGHT, BOWL_RADIUS, BOWL_WALL,
    COLORS, MAX_OBJECTS, WORK_HALF,
};

/// Parses `"<colour> block"` or `"<colour> bowl"` ([`sayzen_schemas::vocab::parse_object`]).
pub fn parse_object(name: &str) -> Result<ObjectSpec, SimError> {
    Ok(sayzen_schemas::vocab::parse_object(name)?)
}

/// Footprint radius used to keep objects apart.
/// The radius an object keeps clear around its centre on the table.
pub fn footprint(kind: ObjectKind) -> f64 {
    match kind {
        ObjectKind::Block => BLOCK_HALF * std::f64::consts::SQRT_2,
        ObjectKind::Bowl => BOWL_RADIUS,
    }
}

/// Where each object starts: `(x, y, yaw)` on the table.
pub type Layout = Vec<(ObjectSpec, [f64; 3])>;

/// Parses the scene's objects and places them: pinned poses as given, the rest drawn from
/// the seed, inside the work area and at least 1 cm apart from each other and from the
/// pinned ones.
pub fn layout(scene: &SceneSpec) -> Result<Layout, SimError> {
    if scene.objects.is_empty() {
        return Err(SimError::BadScene("the scene has no objects".into()));
    }
    if scene.objects.len() > MAX_OBJECTS {
        return Err(SimError::BadScene(format!(
            "the scene has {} objects, at most {MAX_OBJECTS} fit on the table",
            scene.objects.len()
        )));
    }
    let specs = scene
        .objects
        .iter()
        .map(|n| parse_object(n))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, s) in specs.iter().enumerate() {
        if specs[..i].iter().any(|o| o.name == s.name) {
            return Err(SimError::BadScene(format!("`{}` appears twice", s.name)));
        }
    }
    if let Some(poses) = &scene.poses {
        for name in poses.keys() {
            if !specs.iter().any(|s| &s.name == name) {
                return Err(SimError::BadScene(format!(
                    "a pose is pinned for `{name}`, which is not in the scene"
                )));
            }
        }
    }
    let empty = BTreeMap::new();
    let pinned = scene.poses.as_ref().unwrap_or(&empty);
    let mut rng = ChaCha8Rng::seed_from_u64(scene.seed);
    let mut placed: Vec<(ObjectSpec, [f64; 3])> = Vec::new();
    // Pinned objects first (the others keep clear of them), then bowls (they are
    // larger), then blocks; the result keeps the spec order.
    let mut order: Vec<usize> = (0..specs.len()).collect();
    order.sort_by_key(|&i| {
        (
            !pinned.contains_key(&specs[i].name),
            specs[i].kind != ObjectKind::Bowl,
            i,
        )
    });
    let mut slots: Vec<Option<[f64; 3]>> = vec![None; specs.len()];
    for &i in &order {
        let s = &specs[i];
        let r = footprint(s.kind);
        let fits = |x: f64, y: f64, slots: &[Option<[f64; 3]>]| {
            slots.iter().enumerate().all(|(j, p)| match p {
                Some(p) => {
                    let d = ((p[0] - x).powi(2) + (p[1] - y).powi(2)).sqrt();
                    d >= r + footprint(specs[j].kind) + 0.01
                }
                None => true,
            })
        };
        let pose = if let Some(xy) = pinned.get(&s.name) {
            if !xy.iter().all(|v| v.is_finite() && v.abs() <= WORK_HALF) {
                return Err(SimError::BadScene(format!(
                    "pinned pose of `{}` is outside the work area [-{WORK_HALF}, {WORK_HALF}]²",
                    s.name
                )));
            }
            [xy[0], xy[1], 0.0]
        } else {
            let lim = WORK_HALF - r;
            let mut found = None;
            for _ in 0..2000 {
                let x = rng.gen_range(-lim..lim);
                let y = rng.gen_range(-lim..lim);
                let yaw = rng.gen_range(-0.7..0.7);
                if fits(x, y, &slots) {
                    found = Some([x, y, yaw]);
                    break;
                }
            }
            found.ok_or_else(|| {
                SimError::BadScene(format!("no free place on the table for `{}`", s.name))
            })?
        };
        slots[i] = Some(pose);
    }
    for (i, s) in specs.into_iter().enumerate() {
        // Every slot was filled above.
        placed.push((s, slots[i].unwrap_or([0.0; 3])));
    }
    Ok(placed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_bad_names_are_refused() {
        assert_eq!(parse_object("blue  block").unwrap().name, "blue block");
        assert!(parse_object("teal block").is_err());
        assert!(parse_object("blue cup").is_err());
        assert!(parse_object("blue").is_err());
    }

    #[test]
    fn layouts_are_seeded_and_do_not_overlap() {
        let scene = SceneSpec {
            objects: [
                "red block",
                "blue block",
                "yellow block",
                "green block",
                "pink block",
                "gray block",
                "green bowl",
                "red bowl",
            ]
            .map(String::from)
            .to_vec(),
            seed: 7,
            poses: None,
        };
        let a = layout(&scene).unwrap();
        assert_eq!(a, layout(&scene).unwrap());
        for (i, (s, p)) in a.iter().enumerate() {
            for (t, q) in &a[..i] {
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                assert!(
                    d >= footprint(s.kind) + footprint(t.kind),
                    "{} / {}",
                    s.name,
                    t.name
                );
            }
        }
    }

    #[test]
    fn drawn_objects_keep_clear_of_pinned_ones() {
        for seed in 0..40 {
            let scene = SceneSpec {
                objects: ["red bowl", "blue bowl", "green block", "red block"]
                    .map(String::from)
                    .to_vec(),
                seed,
                poses: Some(
                    [("red block".to_string(), [0.0, 0.0])]
                        .into_iter()
                        .collect(),
                ),
            };
            let a = layout(&scene).unwrap();
            let pinned = a[3].1;
            assert_eq!((pinned[0], pinned[1]), (0.0, 0.0));
            for (s, p) in &a[..3] {
                let d = (p[0].powi(2) + p[1].powi(2)).sqrt();
                assert!(
                    d >= footprint(s.kind) + footprint(ObjectKind::Block),
                    "{seed} {}",
                    s.name
                );
            }
        }
    }
}
