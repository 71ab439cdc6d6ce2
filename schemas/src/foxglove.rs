//! Foxglove's well-known messages for `viz/*`, as serde types, with Foxglove's own JSON
//! Schemas (from the npm package `@foxglove/schemas` 2.1.0, MIT) for the MCAP channels.

use serde::{Deserialize, Serialize};

/// Foxglove's JSON Schema text for a `foxglove.*` schema name, if we publish that type.
pub fn schema(name: &str) -> Option<&'static str> {
    Some(match name {
        "foxglove.SceneUpdate" => include_str!("../foxglove/foxglove.SceneUpdate.json"),
        "foxglove.FrameTransforms" => include_str!("../foxglove/foxglove.FrameTransforms.json"),
        "foxglove.RawImage" => include_str!("../foxglove/foxglove.RawImage.json"),
        "foxglove.Log" => include_str!("../foxglove/foxglove.Log.json"),
        _ => return None,
    })
}

/// Foxglove time: seconds and nanoseconds.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Time {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds, below 1e9.
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds.
    pub fn from_nanos(ns: u64) -> Self {
        Time {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A 3-vector.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A quaternion.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// A pose.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl From<crate::Pose> for Pose {
    fn from(p: crate::Pose) -> Self {
        let [x, y, z] = p.position;
        let [qx, qy, qz, qw] = p.orientation;
        Pose {
            position: Vector3 { x, y, z },
            orientation: Quaternion {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            },
        }
    }
}

/// An RGBA colour, components in `[0, 1]`.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// A box primitive.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct CubePrimitive {
    /// Centre pose.
    pub pose: Pose,
    /// Size along each axis, metres.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A cylinder primitive (axis along z).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct CylinderPrimitive {
    /// Centre pose.
    pub pose: Pose,
    /// Bounding box size.
    pub size: Vector3,
    /// Scale of the bottom face.
    pub bottom_scale: f64,
    /// Scale of the top face.
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// A key-value pair of entity metadata.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// One entity of a scene.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct SceneEntity {
    /// Timestamp.
    pub timestamp: Time,
    /// Frame of the entity's poses.
    pub frame_id: String,
    /// Stable id; a later entity with the same id replaces it.
    pub id: String,
    /// Lifetime (zero: until replaced).
    pub lifetime: Time,
    /// Follow the frame when it moves.
    pub frame_locked: bool,
    /// Metadata.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows (unused).
    pub arrows: Vec<serde_json::Value>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres (unused).
    pub spheres: Vec<serde_json::Value>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Lines (unused).
    pub lines: Vec<serde_json::Value>,
    /// Triangles (unused).
    pub triangles: Vec<serde_json::Value>,
    /// Texts (unused).
    pub texts: Vec<serde_json::Value>,
    /// Models (unused).
    pub models: Vec<serde_json::Value>,
}

/// `foxglove.SceneUpdate`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct SceneUpdate {
    /// Deletions (unused).
    pub deletions: Vec<serde_json::Value>,
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.FrameTransform`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct FrameTransform {
    /// Timestamp.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation of the child in the parent.
    pub translation: Vector3,
    /// Rotation of the child in the parent.
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct FrameTransforms {
    /// Transforms.
    pub transforms: Vec<FrameTransform>,
}

/// `foxglove.RawImage`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct RawImage {
    /// Timestamp.
    pub timestamp: Time,
    /// Camera frame.
    pub frame_id: String,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Encoding, e.g. `rgb8`.
    pub encoding: String,
    /// Bytes per row.
    pub step: u32,
    /// Pixel bytes, base64.
    pub data: String,
}

/// `foxglove.Log`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Log {
    /// Timestamp.
    pub timestamp: Time,
    /// 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    /// Message.
    pub message: String,
    /// Logger name.
    pub name: String,
    /// Source file.
    pub file: String,
    /// Source line.
    pub line: u32,
}
