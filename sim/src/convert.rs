//! The one place where rapier's glam types (f32) meet nalgebra's (f64).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};

/// glam vector to nalgebra.
pub fn vec_to_na(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// nalgebra vector to glam.
pub fn vec_to_glam(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// glam quaternion to nalgebra.
pub fn rot_to_na(r: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(
        r.w as f64, r.x as f64, r.y as f64, r.z as f64,
    ))
}

/// nalgebra quaternion to glam.
pub fn rot_to_glam(r: &UnitQuaternion<f64>) -> Rotation {
    let q = r.quaternion();
    Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
}

/// rapier pose to nalgebra isometry.
pub fn pose_to_na(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(vec_to_na(p.translation)),
        rot_to_na(p.rotation),
    )
}

/// nalgebra isometry to rapier pose.
pub fn pose_to_glam(p: &Isometry3<f64>) -> Pose {
    Pose::from_parts(vec_to_glam(&p.translation.vector), rot_to_glam(&p.rotation))
}

/// nalgebra isometry to the message pose.
pub fn pose_to_msg(p: &Isometry3<f64>) -> sayzen_schemas::Pose {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    sayzen_schemas::Pose {
        position: [t.x, t.y, t.z],
        orientation: [q.i, q.j, q.k, q.w],
    }
}

/// The message pose to a nalgebra isometry.
pub fn msg_to_pose(p: &sayzen_schemas::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.position;
    let [qx, qy, qz, qw] = p.orientation;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}
