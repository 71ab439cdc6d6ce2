//! Objects by name ("blue block", "green bowl"): their colours, kinds and sizes.

use crate::{ObjectKind, SceneSpec};

use super::VocabError;

/// Colours an object may have, with their RGB in `[0, 1]`.
pub const COLORS: [(&str, [f32; 3]); 8] = [
    ("red", [0.85, 0.12, 0.12]),
    ("orange", [1.0, 0.55, 0.05]),
    ("yellow", [0.95, 0.85, 0.10]),
    ("green", [0.10, 0.68, 0.22]),
    ("blue", [0.12, 0.30, 0.90]),
    ("purple", [0.55, 0.20, 0.75]),
    ("pink", [1.0, 0.50, 0.72]),
    ("gray", [0.50, 0.50, 0.50]),
];

/// Half the side of the square work area, metres: the area is `[-0.25, 0.25]²`.
pub const WORK_HALF: f64 = 0.25;
/// Half the side of a block (blocks are 4 cm cubes).
pub const BLOCK_HALF: f64 = 0.02;
/// Outer radius of a bowl.
pub const BOWL_RADIUS: f64 = 0.075;
/// Height of a bowl's wall above the table.
pub const BOWL_HEIGHT: f64 = 0.04;
/// Thickness of a bowl's base.
pub const BOWL_BASE: f64 = 0.008;
/// Thickness of a bowl's wall.
pub const BOWL_WALL: f64 = 0.008;

/// Most blocks one bowl holds here: the largest number the scripted place expert puts
/// into one bowl, one after another, with every block `in` it at the end in at least 9
/// scenes of 10 (`cargo run --release -p sayzen-sim --example crowded -- 40`: three 39/40,
/// four 36/40, five 32/40; docs/EXPERTS.md). A plan asking for more is refused.
pub const BOWL_HOLDS: usize = 4;
/// Most blocks one tower has here, measured as [`BOWL_HOLDS`] (towers of three and four
/// 40/40, of five 36/40). A plan asking for a taller one is refused.
pub const TOWER_MAX: usize = 4;

/// Most objects a scene may hold.
pub const MAX_OBJECTS: usize = 12;

/// One object, parsed from its name.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectSpec {
    /// Full name, e.g. `blue block`.
    pub name: String,
    /// Colour word.
    pub color: String,
    /// Block or bowl.
    pub kind: ObjectKind,
}

/// The RGB of a colour word.
pub fn rgb(color: &str) -> Option<[f32; 3]> {
    COLORS.iter().find(|(c, _)| *c == color).map(|(_, v)| *v)
}

/// The noun of a kind: `block` or `bowl`.
pub fn kind_word(kind: ObjectKind) -> &'static str {
    match kind {
        ObjectKind::Block => "block",
        ObjectKind::Bowl => "bowl",
    }
}

/// The colour word of an object name (its first word), if it is one of [`COLORS`].
pub fn colour_of(name: &str) -> Option<&str> {
    let first = name.split_whitespace().next()?;
    rgb(first).map(|_| first)
}

/// Parses `"<colour> block"` or `"<colour> bowl"`.
pub fn parse_object(name: &str) -> Result<ObjectSpec, VocabError> {
    let bad = |reason: String| VocabError::BadObject {
        name: name.to_string(),
        reason,
    };
    let mut words = name.split_whitespace();
    let (Some(color), Some(kind), None) = (words.next(), words.next(), words.next()) else {
        return Err(bad("expected `<colour> block` or `<colour> bowl`".into()));
    };
    if rgb(color).is_none() {
        return Err(bad(format!(
            "unknown colour `{color}` (known: {})",
            COLORS.map(|c| c.0).join(", ")
        )));
    }
    let kind = match kind {
        "block" => ObjectKind::Block,
        "bowl" => ObjectKind::Bowl,
        other => return Err(bad(format!("unknown kind `{other}` (known: block, bowl)"))),
    };
    Ok(ObjectSpec {
        name: format!("{color} {}", kind_word(kind)),
        color: color.to_string(),
        kind,
    })
}

/// Every object the robot knows of of one kind: each colour of [`COLORS`], in order.
pub fn known_objects(kind: ObjectKind) -> impl Iterator<Item = String> {
    COLORS
        .iter()
        .map(move |(c, _)| format!("{c} {}", kind_word(kind)))
}

/// The blocks of a scene, by name, in scene order.
pub fn blocks(scene: &SceneSpec) -> Vec<&String> {
    scene
        .objects
        .iter()
        .filter(|o| o.ends_with("block"))
        .collect()
}

/// The bowls of a scene, by name, in scene order.
pub fn bowls(scene: &SceneSpec) -> Vec<&String> {
    scene
        .objects
        .iter()
        .filter(|o| o.ends_with("bowl"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_names_parse_or_say_why_not() {
        let o = parse_object("blue  block").unwrap();
        assert_eq!((o.name.as_str(), o.color.as_str()), ("blue block", "blue"));
        assert_eq!(o.kind, ObjectKind::Block);
        for bad in ["blue", "teal block", "blue cup", "big blue block", ""] {
            assert!(parse_object(bad).is_err(), "{bad:?}");
        }
        assert_eq!(colour_of("pink bowl"), Some("pink"));
        assert_eq!(colour_of("teal bowl"), None);
        assert_eq!(known_objects(ObjectKind::Bowl).count(), COLORS.len());
    }
}
