//! The Fetch arm as a kinematic chain: the torso lift and the seven arm
//! joints from `torso_lift_link` to `gripper_link`, with the joint origins,
//! axes and limits of the real robot (read off `fetch.urdf`, encoded by hand).
//!
//! Every arm joint's origin is a pure translation and every axis a
//! principal axis, so forward kinematics is seven translate-then-rotate
//! steps; the geometric Jacobian comes out of the same pass.

use nalgebra::{Isometry3, Matrix3, Matrix6x1, Translation3, UnitQuaternion, Vector3};

use crate::fetch::{TORSO_LIFT_ORIGIN, TORSO_LIFT_RANGE};

/// Arm joints.
pub const ARM_DOF: usize = 7;

/// A joint angle vector, shoulder pan first.
pub type ArmJoints = [f64; ARM_DOF];

/// A principal rotation axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn unit(self) -> Vector3<f64> {
        match self {
            Axis::X => Vector3::x(),
            Axis::Y => Vector3::y(),
            Axis::Z => Vector3::z(),
        }
    }

    /// The rotation by `angle` about this axis.
    fn rotation(self, angle: f64) -> Matrix3<f64> {
        let (s, c) = angle.sin_cos();
        match self {
            Axis::X => Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
            Axis::Y => Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
            Axis::Z => Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        }
    }
}

/// One revolute arm joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmJoint {
    pub name: &'static str,
    /// Origin in the parent link's frame.
    pub origin: [f64; 3],
    pub axis: Axis,
    /// Position limits (rad); `None` for the continuous roll joints.
    pub limits: Option<(f64, f64)>,
    /// Velocity limit (rad/s).
    pub max_velocity: f64,
}

/// The arm, shoulder to wrist (`fetch.urdf`).
pub const FETCH_ARM: [ArmJoint; ARM_DOF] = [
    ArmJoint { name: "shoulder_pan_joint", origin: [0.119525, 0.0, 0.34858], axis: Axis::Z, limits: Some((-1.6056, 1.6056)), max_velocity: 1.256 },
    ArmJoint { name: "shoulder_lift_joint", origin: [0.117, 0.0, 0.06], axis: Axis::Y, limits: Some((-1.221, 1.518)), max_velocity: 1.454 },
    ArmJoint { name: "upperarm_roll_joint", origin: [0.219, 0.0, 0.0], axis: Axis::X, limits: None, max_velocity: 1.571 },
    ArmJoint { name: "elbow_flex_joint", origin: [0.133, 0.0, 0.0], axis: Axis::Y, limits: Some((-2.251, 2.251)), max_velocity: 1.521 },
    ArmJoint { name: "forearm_roll_joint", origin: [0.197, 0.0, 0.0], axis: Axis::X, limits: None, max_velocity: 1.571 },
    ArmJoint { name: "wrist_flex_joint", origin: [0.1245, 0.0, 0.0], axis: Axis::Y, limits: Some((-2.16, 2.16)), max_velocity: 2.268 },
    ArmJoint { name: "wrist_roll_joint", origin: [0.1385, 0.0, 0.0], axis: Axis::X, limits: None, max_velocity: 2.268 },
];

/// `gripper_link` on `wrist_roll_link` (fixed).
pub const GRIPPER_ORIGIN: [f64; 3] = [0.16645, 0.0, 0.0];
/// Finger travel (each finger, prismatic, m) and speed.
pub const FINGER_RANGE_M: (f64, f64) = (0.0, 0.05);
pub const FINGER_MAX_VELOCITY: f64 = 0.05;
/// Torso speed (m/s).
pub const TORSO_MAX_VELOCITY: f64 = 0.1;

/// Where the arm rests between actions and travels: tucked beside the
/// torso's front.
pub const READY_JOINTS: ArmJoints = [1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0];

/// The range a joint's angle is drawn from or clamped to: its limits, or
/// one turn either way for a continuous joint.
pub fn joint_range(joint: &ArmJoint) -> (f64, f64) {
    joint.limits.unwrap_or((-std::f64::consts::PI, std::f64::consts::PI))
}

/// `torso_lift_link` in `base_link` at a torso lift.
pub fn torso_in_base(torso_lift_m: f64) -> Isometry3<f64> {
    let lift = torso_lift_m.clamp(TORSO_LIFT_RANGE.0, TORSO_LIFT_RANGE.1);
    Isometry3::translation(TORSO_LIFT_ORIGIN[0], TORSO_LIFT_ORIGIN[1], TORSO_LIFT_ORIGIN[2] + lift)
}

/// Rigid transform as rotation matrix and translation (cheaper to chain
/// than quaternions in the inner loop).
#[derive(Debug, Clone, Copy)]
struct Frame {
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

impl Frame {
    fn identity() -> Self {
        Frame { r: Matrix3::identity(), p: Vector3::zeros() }
    }

    /// This frame, then a translation by `origin`, then a rotation.
    fn step(&self, origin: &[f64; 3], rotation: &Matrix3<f64>) -> Frame {
        Frame { r: self.r * rotation, p: self.p + self.r * Vector3::new(origin[0], origin[1], origin[2]) }
    }

    fn isometry(&self) -> Isometry3<f64> {
        // Shepperd's closed form: `from_matrix` iterates to a tolerance
        // too loose for 1e-5 IK targets.
        let rotation = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(self.r));
        Isometry3::from_parts(Translation3::from(self.p), rotation)
    }
}

/// The link frames of one configuration, in `torso_lift_link`: after each
/// arm joint (7) and the gripper.
#[derive(Debug, Clone)]
pub struct ArmFrames {
    pub links: [Isometry3<f64>; ARM_DOF],
    pub gripper: Isometry3<f64>,
}

/// Forward kinematics: `gripper_link` in `torso_lift_link`.
pub fn forward(q: &ArmJoints) -> Isometry3<f64> {
    chain(q).1.isometry()
}

/// Every link frame of `q`, in `torso_lift_link`.
pub fn frames(q: &ArmJoints) -> ArmFrames {
    let (links, gripper) = chain(q);
    ArmFrames { links: links.map(|f| f.isometry()), gripper: gripper.isometry() }
}

fn chain(q: &ArmJoints) -> ([Frame; ARM_DOF], Frame) {
    let mut links = [Frame::identity(); ARM_DOF];
    let mut f = Frame::identity();
    for (i, joint) in FETCH_ARM.iter().enumerate() {
        f = f.step(&joint.origin, &joint.axis.rotation(q[i]));
        links[i] = f;
    }
    let gripper = f.step(&GRIPPER_ORIGIN, &Matrix3::identity());
    (links, gripper)
}

/// Gripper pose and the 6 × 7 geometric Jacobian (linear rows first) in
/// `torso_lift_link`, in one pass.
pub fn forward_with_jacobian(q: &ArmJoints) -> (Matrix3<f64>, Vector3<f64>, nalgebra::SMatrix<f64, 6, ARM_DOF>) {
    let (links, gripper) = chain(q);
    let mut j = nalgebra::SMatrix::<f64, 6, ARM_DOF>::zeros();
    for (i, joint) in FETCH_ARM.iter().enumerate() {
        let axis = links[i].r * joint.axis.unit();
        let linear = axis.cross(&(gripper.p - links[i].p));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
    }
    (gripper.r, gripper.p, j)
}

/// The pose error (position, then orientation as a rotation vector) from
/// the pose (`r`, `p`) to `target`, in the base of the chain.
pub fn pose_error(r: &Matrix3<f64>, p: &Vector3<f64>, target_r: &Matrix3<f64>, target_p: &Vector3<f64>) -> Matrix6x1<f64> {
    let dp = target_p - p;
    let dr = target_r * r.transpose();
    // The rotation vector from the skew part (sin θ · axis) and atan2, which
    // stays exact for the tiny angles near convergence, where acos of the
    // trace loses half the digits.
    let v = 0.5 * Vector3::new(dr[(2, 1)] - dr[(1, 2)], dr[(0, 2)] - dr[(2, 0)], dr[(1, 0)] - dr[(0, 1)]);
    let (sin, cos) = (v.norm(), (dr.trace() - 1.0) / 2.0);
    let angle = sin.atan2(cos);
    let w = if sin < 1e-9 && cos > 0.0 {
        v
    } else if std::f64::consts::PI - angle < 1e-6 {
        nalgebra::Rotation3::from_matrix_unchecked(dr).scaled_axis()
    } else {
        v * (angle / sin)
    };
    Matrix6x1::new(dp.x, dp.y, dp.z, w.x, w.y, w.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_zero_configuration_stretches_the_arm_forward() {
        let g = forward(&[0.0; ARM_DOF]);
        let x: f64 = FETCH_ARM.iter().map(|j| j.origin[0]).sum::<f64>() + GRIPPER_ORIGIN[0];
        let z: f64 = FETCH_ARM.iter().map(|j| j.origin[2]).sum();
        assert!((g.translation.vector - Vector3::new(x, 0.0, z)).norm() < 1e-12);
        assert!(g.rotation.angle() < 1e-12);
    }

    #[test]
    fn the_jacobian_matches_finite_differences() {
        let q = [0.3, -0.4, 1.1, 0.8, -0.7, 0.5, 2.0];
        let (r, p, j) = forward_with_jacobian(&q);
        let h = 1e-6;
        for i in 0..ARM_DOF {
            let mut dq = q;
            dq[i] += h;
            let (r2, p2, _) = forward_with_jacobian(&dq);
            let e = pose_error(&r, &p, &r2, &p2) / h;
            for k in 0..6 {
                assert!((e[k] - j[(k, i)]).abs() < 1e-5, "joint {i} row {k}: {} vs {}", e[k], j[(k, i)]);
            }
        }
    }

    #[test]
    fn shoulder_pan_turns_the_arm_left() {
        let g = forward(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(g.translation.y > 0.3, "{}", g.translation.vector);
    }
}
