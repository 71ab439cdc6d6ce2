//! Kinematics of the 6-DoF arm: UR5 Denavit–Hartenberg parameters, forward kinematics,
//! the geometric Jacobian and damped least-squares inverse kinematics (nalgebra, f64).
//!
//! Frames: `base` is the arm's mounting frame on the table edge; `tool` is the tip of the
//! suction cup, its z axis pointing out of the cup. Everything here is in the base frame;
//! the world module places the base.

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// Number of joints.
pub const DOF: usize = 6;
/// Joint names, base to wrist.
pub const JOINT_NAMES: [&str; DOF] = [
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
];
/// UR5 DH link offsets `d` (m).
pub const D: [f64; DOF] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
/// UR5 DH link lengths `a` (m).
pub const A: [f64; DOF] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
/// UR5 DH twists `alpha` (rad).
pub const ALPHA: [f64; DOF] = [
    std::f64::consts::FRAC_PI_2,
    0.0,
    0.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];
/// Length of the suction cup beyond the wrist flange (m).
pub const CUP_LENGTH: f64 = 0.05;
/// Radius of the suction cup (m).
pub const CUP_RADIUS: f64 = 0.012;

/// Joint position limits (rad): the shoulder lift stays above the table, the elbow within
/// one half turn, so that the solver never flips between elbow-up and elbow-down.
pub const LOWER: [f64; DOF] = [-2.0 * PI, -PI, -PI + 0.05, -2.0 * PI, -2.0 * PI, -2.0 * PI];
/// Upper joint position limits (rad).
pub const UPPER: [f64; DOF] = [2.0 * PI, 0.0, -0.05, 2.0 * PI, 2.0 * PI, 2.0 * PI];
/// Joint velocity limits (rad/s), as a UR5's.
pub const MAX_VELOCITY: [f64; DOF] = [PI, PI, PI, PI, PI, PI];

use std::f64::consts::PI;

/// Joint positions.
pub type Joints = [f64; DOF];

fn dh(i: usize, theta: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    ) * Isometry3::translation(A[i], 0.0, D[i])
        * Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ALPHA[i]),
        )
}

/// Frames `base_from_joint_i` for i = 0 (the base itself) ..= 6 (the flange), then the tool.
pub fn frames(q: &Joints) -> [Isometry3<f64>; DOF + 2] {
    let mut out = [Isometry3::identity(); DOF + 2];
    for i in 0..DOF {
        out[i + 1] = out[i] * dh(i, q[i]);
    }
    out[DOF + 1] = out[DOF] * Isometry3::translation(0.0, 0.0, CUP_LENGTH);
    out
}

/// Pose of the tool (cup tip) in the base frame.
pub fn forward(q: &Joints) -> Isometry3<f64> {
    frames(q)[DOF + 1]
}

/// Geometric Jacobian of the tool in the base frame: rows vx, vy, vz, wx, wy, wz.
pub fn jacobian(q: &Joints) -> Matrix6<f64> {
    let f = frames(q);
    let tip = f[DOF + 1].translation.vector;
    let mut j = Matrix6::zeros();
    for i in 0..DOF {
        let z = f[i].rotation * Vector3::z();
        let p = f[i].translation.vector;
        let v = z.cross(&(tip - p));
        for r in 0..3 {
            j[(r, i)] = v[r];
            j[(r + 3, i)] = z[r];
        }
    }
    j
}

/// Tool orientation pointing straight down with the given yaw about the vertical.
pub fn down_with_yaw(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
}

/// Yaw of a tool orientation: the heading of its x axis in the horizontal plane.
pub fn yaw_of(rotation: &UnitQuaternion<f64>) -> f64 {
    let x = rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// Clamps joint positions to their limits.
pub fn clamp_to_limits(q: &mut Joints) {
    for i in 0..DOF {
        q[i] = q[i].clamp(LOWER[i], UPPER[i]);
    }
}

/// Damped least-squares IK toward `target` (base frame), starting from `seed`.
///
/// Always returns joint positions within limits; when the target is out of reach the
/// result is the closest the solver got (the caller clips targets to the workspace first).
pub fn inverse(target: &Isometry3<f64>, seed: &Joints, iterations: usize) -> Joints {
    const LAMBDA: f64 = 0.03;
    let mut q = *seed;
    for _ in 0..iterations {
        let current = forward(&q);
        let dp = target.translation.vector - current.translation.vector;
        let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
        let err = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        if err.norm() < 1e-7 {
            break;
        }
        let j = jacobian(&q);
        let jjt = j * j.transpose() + Matrix6::identity() * (LAMBDA * LAMBDA);
        let Some(step) = jjt.lu().solve(&err) else {
            break;
        };
        let dq = j.transpose() * step;
        // Limit each iteration's joint step so the solver stays on its branch.
        let scale = (0.3 / dq.amax()).min(1.0);
        for i in 0..DOF {
            q[i] += dq[i] * scale;
        }
        clamp_to_limits(&mut q);
    }
    q
}

/// Joint positions of the arm's home pose: cup down, above the middle of the near half of
/// the work area.
pub fn home_seed() -> Joints {
    [1.919, -1.148, -2.237, -1.328, PI / 2.0, 0.348]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = home_seed();
        let j = jacobian(&q);
        let h = 1e-6;
        for i in 0..DOF {
            let mut qp = q;
            qp[i] += h;
            let d = (forward(&qp).translation.vector - forward(&q).translation.vector) / h;
            for r in 0..3 {
                assert!((d[r] - j[(r, i)]).abs() < 1e-4, "joint {i} row {r}");
            }
        }
    }

    #[test]
    fn ik_reaches_a_downward_pose() {
        let target = Isometry3::from_parts(Translation3::new(0.05, 0.45, 0.10), down_with_yaw(0.3));
        let q = inverse(&target, &home_seed(), 200);
        let got = forward(&q);
        assert!((got.translation.vector - target.translation.vector).norm() < 1e-4);
        assert!(got.rotation.angle_to(&target.rotation) < 1e-3);
        assert!((yaw_of(&got.rotation) - 0.3).abs() < 1e-3);
    }
}
