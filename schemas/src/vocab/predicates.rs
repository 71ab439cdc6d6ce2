//! Success predicates of DESIGN.md — `in(A, B)`, `on(A, B)`, `held(A)`, `at(A, ZONE)` —
//! parsed from text and evaluated on world state.
//!
//! Zones are halves and the centre of the 0.5 m work area, seen from behind the robot
//! (the robot stands at −y and faces +y): `left` x < −0.08, `right` x > 0.08, `top`
//! (far side) y > 0.08, `bottom` (near side) y < −0.08, `middle` |x|, |y| < 0.08.

use std::fmt;

use crate::{ObjectKind, WorldState};

use super::objects::{BLOCK_HALF, BOWL_HEIGHT};
use super::VocabError;

/// A zone of the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Zone {
    /// x < −0.08.
    Left,
    /// x > 0.08.
    Right,
    /// y > 0.08, the far side.
    Top,
    /// y < −0.08, the near side.
    Bottom,
    /// |x| < 0.08 and |y| < 0.08.
    Middle,
}

/// All zones, in a fixed order.
pub const ZONES: [Zone; 5] = [
    Zone::Left,
    Zone::Right,
    Zone::Top,
    Zone::Bottom,
    Zone::Middle,
];

/// Distance from the centre line a zone starts at.
pub const ZONE_EDGE: f64 = 0.08;

impl Zone {
    /// Parses a zone word: a predicate's name or a side word (`far` is `top`, `near`
    /// is `bottom`).
    pub fn parse(s: &str) -> Option<Zone> {
        Some(match s {
            "left" => Zone::Left,
            "right" => Zone::Right,
            "top" | "far" => Zone::Top,
            "bottom" | "near" => Zone::Bottom,
            "middle" => Zone::Middle,
            _ => return None,
        })
    }

    /// The side of the table as a person names it, seen from the robot: `far`,
    /// `near`, `left`, `right` (and `middle`). The skill texts use these words.
    pub fn side(self) -> &'static str {
        match self {
            Zone::Top => "far",
            Zone::Bottom => "near",
            z => z.name(),
        }
    }

    /// The zone word of the predicates (`at(A, top)`).
    pub fn name(self) -> &'static str {
        match self {
            Zone::Left => "left",
            Zone::Right => "right",
            Zone::Top => "top",
            Zone::Bottom => "bottom",
            Zone::Middle => "middle",
        }
    }

    /// Whether the table point `(x, y)` lies in the zone.
    pub fn contains(self, x: f64, y: f64) -> bool {
        match self {
            Zone::Left => x < -ZONE_EDGE,
            Zone::Right => x > ZONE_EDGE,
            Zone::Top => y > ZONE_EDGE,
            Zone::Bottom => y < -ZONE_EDGE,
            Zone::Middle => x.abs() < ZONE_EDGE && y.abs() < ZONE_EDGE,
        }
    }

    /// A point well inside the zone.
    pub fn centre(self) -> [f64; 2] {
        match self {
            Zone::Left => [-0.17, 0.0],
            Zone::Right => [0.17, 0.0],
            Zone::Top => [0.0, 0.17],
            Zone::Bottom => [0.0, -0.17],
            Zone::Middle => [0.0, 0.0],
        }
    }
}

/// A success predicate.
#[derive(Clone, Debug, PartialEq)]
pub enum Predicate {
    /// A rests inside bowl B.
    In(String, String),
    /// A rests on top of block B.
    On(String, String),
    /// A is held by the gripper.
    Held(String),
    /// A rests on the table in a zone.
    At(String, Zone),
}

impl fmt::Display for Predicate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Predicate::In(a, b) => write!(f, "in({a}, {b})"),
            Predicate::On(a, b) => write!(f, "on({a}, {b})"),
            Predicate::Held(a) => write!(f, "held({a})"),
            Predicate::At(a, z) => write!(f, "at({a}, {})", z.name()),
        }
    }
}

impl Predicate {
    /// Parses `in(A, B)`, `on(A, B)`, `held(A)` or `at(A, ZONE)`.
    pub fn parse(text: &str) -> Result<Predicate, VocabError> {
        let bad = |reason: &str| VocabError::BadPredicate {
            text: text.to_string(),
            reason: reason.to_string(),
        };
        let t = text.trim();
        let open = t.find('(').ok_or_else(|| bad("expected NAME(ARGS)"))?;
        if !t.ends_with(')') {
            return Err(bad("expected a closing `)`"));
        }
        let name = t[..open].trim();
        let args: Vec<String> = t[open + 1..t.len() - 1]
            .split(',')
            .map(|a| a.split_whitespace().collect::<Vec<_>>().join(" "))
            .collect();
        if args.iter().any(|a| a.is_empty()) {
            return Err(bad("an argument is empty"));
        }
        match (name, args.as_slice()) {
            ("in", [a, b]) => Ok(Predicate::In(a.clone(), b.clone())),
            ("on", [a, b]) => Ok(Predicate::On(a.clone(), b.clone())),
            ("held", [a]) => Ok(Predicate::Held(a.clone())),
            ("at", [a, z]) => Zone::parse(z)
                .map(|z| Predicate::At(a.clone(), z))
                .ok_or_else(|| bad("unknown zone (left, right, top, bottom, middle)")),
            ("in" | "on" | "at", _) => Err(bad("expected two arguments")),
            ("held", _) => Err(bad("expected one argument")),
            _ => Err(bad("unknown predicate (in, on, held, at)")),
        }
    }

    /// Whether the predicate holds in `state`. Objects not in the state make it false.
    pub fn holds(&self, state: &WorldState) -> bool {
        let find = |n: &str| state.objects.iter().find(|o| o.name == n);
        let held = |n: &str| state.held.as_deref() == Some(n);
        match self {
            Predicate::In(a, b) => match (find(a), find(b)) {
                (Some(a), Some(b)) if b.kind == ObjectKind::Bowl && !held(&a.name) => {
                    let [ax, ay, az] = a.pose.position;
                    let [bx, by, _] = b.pose.position;
                    let r = ((ax - bx).powi(2) + (ay - by).powi(2)).sqrt();
                    r < 0.06 && az < BOWL_HEIGHT + BLOCK_HALF
                }
                _ => false,
            },
            Predicate::On(a, b) => match (find(a), find(b)) {
                (Some(a), Some(b))
                    if a.name != b.name && b.kind == ObjectKind::Block && !held(&a.name) =>
                {
                    let [ax, ay, az] = a.pose.position;
                    let [bx, by, bz] = b.pose.position;
                    let r = ((ax - bx).powi(2) + (ay - by).powi(2)).sqrt();
                    let dz = az - bz;
                    r < 0.6 * 2.0 * BLOCK_HALF && dz > 1.5 * BLOCK_HALF && dz < 2.5 * BLOCK_HALF
                }
                _ => false,
            },
            Predicate::Held(a) => find(a).is_some() && held(a),
            Predicate::At(a, z) => match find(a) {
                Some(o) if !held(&o.name) => {
                    let [x, y, zc] = o.pose.position;
                    zc < 3.0 * BLOCK_HALF && z.contains(x, y)
                }
                _ => false,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn predicates_parse_and_print() {
        for t in [
            "in(blue block, green bowl)",
            "on(red block, blue block)",
            "held(red block)",
            "at(red block, left)",
        ] {
            assert_eq!(Predicate::parse(t).unwrap().to_string(), t);
        }
        for bad in [
            "in(a)",
            "held(a, b)",
            "at(a, nowhere)",
            "near(a, b)",
            "in(a, b",
            "",
            "in(, b)",
        ] {
            assert!(Predicate::parse(bad).is_err(), "{bad:?}");
        }
    }
}
