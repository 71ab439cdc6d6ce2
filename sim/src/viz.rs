//! The world as Foxglove sees it: `foxglove.SceneUpdate` (table, blocks, bowls, arm links),
//! `foxglove.FrameTransforms` (objects, tool, camera) and `foxglove.RawImage` (camera).

use base64::Engine;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sayzen_schemas::foxglove::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, KeyValuePair, Pose,
    Quaternion, RawImage, SceneEntity, SceneUpdate, Time, Vector3 as FVec,
};
use sayzen_schemas::ObjectKind;

use crate::camera::Frame;
use crate::convert::pose_to_msg;
use crate::scene::{self, BLOCK_HALF, BOWL_BASE, BOWL_HEIGHT, BOWL_RADIUS, BOWL_WALL};
use crate::World;

/// The fixed frame everything is drawn in.
pub const WORLD_FRAME: &str = "world";
/// The camera's optical frame.
pub const CAMERA_FRAME: &str = "camera";

fn fpose(p: &Isometry3<f64>) -> Pose {
    pose_to_msg(p).into()
}

fn color(rgb: [f32; 3]) -> Color {
    Color {
        r: rgb[0] as f64,
        g: rgb[1] as f64,
        b: rgb[2] as f64,
        a: 1.0,
    }
}

fn v(x: f64, y: f64, z: f64) -> FVec {
    FVec { x, y, z }
}

fn entity(stamp: Time, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: stamp,
        frame_id: WORLD_FRAME.to_string(),
        id: id.to_string(),
        ..Default::default()
    }
}

/// The whole scene, for `viz/scene`.
pub fn scene_update(world: &World, stamp_ns: u64) -> SceneUpdate {
    let stamp = Time::from_nanos(stamp_ns);
    let mut entities = Vec::new();
    let mut table = entity(stamp, "table");
    table.cubes.push(CubePrimitive {
        pose: fpose(&Isometry3::translation(0.0, -0.1, -0.025)),
        size: v(1.2, 1.0, 0.05),
        color: color([0.78, 0.64, 0.46]),
    });
    entities.push(table);
    for (spec, pose) in world.objects() {
        let rgb = scene::rgb(&spec.color).unwrap_or([0.5; 3]);
        let mut e = entity(stamp, &spec.name);
        e.metadata.push(KeyValuePair {
            key: "kind".into(),
            value: format!("{:?}", spec.kind).to_lowercase(),
        });
        match spec.kind {
            ObjectKind::Block => e.cubes.push(CubePrimitive {
                pose: fpose(&pose),
                size: v(2.0 * BLOCK_HALF, 2.0 * BLOCK_HALF, 2.0 * BLOCK_HALF),
                color: color(rgb),
            }),
            ObjectKind::Bowl => {
                e.cylinders.push(CylinderPrimitive {
                    pose: fpose(&(pose * Isometry3::translation(0.0, 0.0, BOWL_BASE / 2.0))),
                    size: v(2.0 * BOWL_RADIUS, 2.0 * BOWL_RADIUS, BOWL_BASE),
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color: color(rgb),
                });
                let mid = BOWL_RADIUS - BOWL_WALL / 2.0;
                let len = 2.0 * mid * (std::f64::consts::PI / 8.0).tan() + BOWL_WALL;
                for k in 0..8 {
                    let theta = k as f64 * std::f64::consts::PI / 4.0;
                    let local = Isometry3::from_parts(
                        Vector3::new(mid * theta.cos(), mid * theta.sin(), BOWL_HEIGHT / 2.0)
                            .into(),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
                    );
                    e.cubes.push(CubePrimitive {
                        pose: fpose(&(pose * local)),
                        size: v(BOWL_WALL, len, BOWL_HEIGHT),
                        color: color(rgb),
                    });
                }
            }
        }
        entities.push(e);
    }
    let mut arm = entity(stamp, "arm");
    for (pose, r, len) in world.link_poses() {
        // Our links run along their local y; Foxglove's cylinders along z.
        let y_from_z =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
        arm.cylinders.push(CylinderPrimitive {
            pose: fpose(&(pose * Isometry3::from_parts(Vector3::zeros().into(), y_from_z))),
            size: v(2.0 * r, 2.0 * r, len),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: color([0.28, 0.29, 0.33]),
        });
    }
    entities.push(arm);
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

fn transform(stamp: Time, child: &str, p: &Isometry3<f64>) -> FrameTransform {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    FrameTransform {
        timestamp: stamp,
        parent_frame_id: WORLD_FRAME.to_string(),
        child_frame_id: child.to_string(),
        translation: v(t.x, t.y, t.z),
        rotation: Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    }
}

/// Frames of the tool, the camera and every object, for `viz/tf`.
pub fn frame_transforms(world: &World, stamp_ns: u64) -> FrameTransforms {
    let stamp = Time::from_nanos(stamp_ns);
    let mut transforms = vec![transform(stamp, "tool", &world.world_from_tool())];
    if let Some(c) = world.camera() {
        transforms.push(transform(stamp, CAMERA_FRAME, &c.world_from_camera()));
    }
    for (spec, pose) in world.objects() {
        transforms.push(transform(stamp, &spec.name.replace(' ', "_"), &pose));
    }
    FrameTransforms { transforms }
}

/// A camera frame as `foxglove.RawImage` (`rgb8`), for `viz/camera`.
pub fn raw_image(frame: &Frame, stamp_ns: u64) -> RawImage {
    RawImage {
        timestamp: Time::from_nanos(stamp_ns),
        frame_id: CAMERA_FRAME.to_string(),
        width: frame.width,
        height: frame.height,
        encoding: "rgb8".to_string(),
        step: frame.width * 3,
        data: base64::engine::general_purpose::STANDARD.encode(&frame.rgb),
    }
}
