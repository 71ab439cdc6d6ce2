//! Where a place into a bowl puts its block when the bowl already holds some.

use sayzen_schemas::{ObjectKind, ObjectState, WorldState};

use crate::scene::{BLOCK_HALF, BOWL_BASE, BOWL_RADIUS, BOWL_WALL};

/// How far from a bowl's centre (x, y) a block in it can be: the wall's inner face less a
/// block's half-diagonal, less a few millimetres.
const BOWL_REACH: f64 = BOWL_RADIUS - BOWL_WALL - BLOCK_HALF * std::f64::consts::SQRT_2 - 0.004;

/// The blocks (other than `held`) resting inside `bowl`, by their centres.
fn bowl_contents<'a>(
    state: &'a WorldState,
    bowl: &'a ObjectState,
    held: &'a str,
) -> impl Iterator<Item = [f64; 3]> + 'a {
    state
        .objects
        .iter()
        .filter(move |o| o.kind == ObjectKind::Block && o.name != held)
        .map(|o| o.pose.position)
        .filter(move |p| {
            let r = ((p[0] - bowl.pose.position[0]).powi(2)
                + (p[1] - bowl.pose.position[1]).powi(2))
            .sqrt();
            r < BOWL_RADIUS
        })
}

/// Where in `bowl` a place puts its block: the centre of an empty bowl; otherwise the
/// point within reach of the centre farthest from the blocks already in it (on rings of
/// 12 points, the centre first, so ties keep the nearer point).
pub fn bowl_spot(state: &WorldState, bowl: &ObjectState, held: &str) -> [f64; 2] {
    let [bx, by, _] = bowl.pose.position;
    let contents: Vec<[f64; 3]> = bowl_contents(state, bowl, held).collect();
    let mut best = ([bx, by], f64::NEG_INFINITY);
    let ring = |k: usize, r: f64| {
        let a = k as f64 * std::f64::consts::PI / 6.0;
        [bx + r * a.cos(), by + r * a.sin()]
    };
    let cands = std::iter::once([bx, by])
        .chain((0..12).map(|k| ring(k, 0.5 * BOWL_REACH)))
        .chain((0..12).map(|k| ring(k, BOWL_REACH)));
    for c in cands {
        let clear = contents
            .iter()
            .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        if clear > best.1 + 1e-9 {
            best = (c, clear);
        }
    }
    best.0
}

/// The height a block placed at `spot` in a bowl comes down to: the bowl's base, or the
/// top of a block already in the bowl that it would overlap.
pub(super) fn bowl_floor(state: &WorldState, spot: [f64; 2], held: &str) -> f64 {
    state
        .objects
        .iter()
        .filter(|o| o.kind == ObjectKind::Block && o.name != held)
        .map(|o| o.pose.position)
        .filter(|p| {
            ((p[0] - spot[0]).powi(2) + (p[1] - spot[1]).powi(2)).sqrt()
                < 2.0 * BLOCK_HALF * std::f64::consts::SQRT_2
        })
        .map(|p| p[2] + BLOCK_HALF)
        .fold(BOWL_BASE, f64::max)
}

#[cfg(test)]
mod tests {
    use sayzen_schemas::{Header, SceneSpec};

    use super::super::{run, Expert, Task};
    use crate::predicates::Predicate;
    use crate::{SimConfig, World};

    /// Every block of a scene into one bowl, one after another: each later one goes
    /// where the bowl is still free, so all of them end in it (before the free spot,
    /// each was dropped on the centre and the later ones stood stacked above the rim:
    /// 4 of 40 scenes, `--example crowded`).
    #[test]
    fn blocks_put_one_after_another_into_a_bowl_all_end_in_it() {
        let mut ok = 0;
        for seed in 0..10u64 {
            let blocks = ["red block", "blue block", "yellow block"];
            let scene = SceneSpec {
                objects: blocks
                    .iter()
                    .map(|b| b.to_string())
                    .chain(["green bowl".to_string()])
                    .collect(),
                seed: 500 + seed,
                poses: None,
            };
            let mut world = World::new(SimConfig::without_camera(), &scene).unwrap();
            for b in blocks {
                for t in [Task::Pick(b.into()), Task::PlaceIn("green bowl".into())] {
                    run(&mut world, &mut Expert::new(t));
                }
            }
            let state = world.state(Header::new("t"));
            ok += blocks
                .iter()
                .all(|b| Predicate::In(b.to_string(), "green bowl".into()).holds(&state))
                as u32;
        }
        assert!(ok >= 9, "{ok}/10 scenes with all three blocks in the bowl");
    }
}
