//! Kinematic facts of the Fetch robot, encoded by hand from the robot's
//! description (joint origins, axes and limits of `fetch.urdf`).
//!
//! Frames follow ROS: `base_link` at the floor under the base centre, x
//! forward, y left, z up. Camera optical frames have z along the view, x
//! right and y down in the image.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// The torso's prismatic joint: origin in `base_link` and travel.
pub const TORSO_LIFT_ORIGIN: [f64; 3] = [-0.086875, 0.0, 0.37743];
pub const TORSO_LIFT_RANGE: (f64, f64) = (0.0, 0.38615);

/// `head_pan_joint` (about z) on `torso_lift_link`.
pub const HEAD_PAN_ORIGIN: [f64; 3] = [0.053125, 0.0, 0.603001417713939];
pub const HEAD_PAN_RANGE: (f64, f64) = (-1.57, 1.57);
/// `head_tilt_joint` (about y, positive looks down) on `head_pan_link`.
pub const HEAD_TILT_ORIGIN: [f64; 3] = [0.14253, 0.0, 0.057999];
pub const HEAD_TILT_RANGE: (f64, f64) = (-0.76, 1.45);
/// Both head joints' velocity limit (rad/s).
pub const HEAD_JOINT_VELOCITY: f64 = 1.57;
/// `head_camera_link` on `head_tilt_link`, and the depth frame on it.
pub const HEAD_CAMERA_ORIGIN: [f64; 3] = [0.055, 0.0, 0.0225];
pub const HEAD_CAMERA_DEPTH_ORIGIN: [f64; 3] = [0.0, 0.045, 0.0];

/// The head camera (a PrimeSense Carmine 1.09 short-range sensor): depth
/// image size, horizontal field of view and the range it returns.
pub const DEPTH_WIDTH: usize = 640;
pub const DEPTH_HEIGHT: usize = 480;
/// 60°, as the URDF states it (1.0472 rad).
pub const DEPTH_HFOV_RAD: f64 = std::f64::consts::FRAC_PI_3;
pub const DEPTH_RANGE_M: (f64, f64) = (0.35, 1.4);

/// The torso height the robot perceives shelves from: the head sees over
/// the front row's tops.
pub const PERCEIVE_TORSO_M: f64 = 0.38;

/// The pick station, the robot's tote on a stand in front of it on the
/// left, in `base_link`: closing the gripper there takes the next item.
pub const TOTE_IN_BASE_M: [f64; 3] = [0.60, 0.20, 0.88];

/// [`TOTE_IN_BASE_M`] as a pose (upright, axes of `base_link`).
pub fn tote_in_base() -> Isometry3<f64> {
    Isometry3::translation(TOTE_IN_BASE_M[0], TOTE_IN_BASE_M[1], TOTE_IN_BASE_M[2])
}

fn translation(v: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), UnitQuaternion::identity())
}

/// Where the head looks from: torso lift and head joint angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPose {
    pub torso_lift_m: f64,
    pub pan_rad: f64,
    pub tilt_rad: f64,
}

impl HeadPose {
    /// The joint values clamped to the robot's limits.
    pub fn clamped(self) -> Self {
        HeadPose {
            torso_lift_m: self.torso_lift_m.clamp(TORSO_LIFT_RANGE.0, TORSO_LIFT_RANGE.1),
            pan_rad: self.pan_rad.clamp(HEAD_PAN_RANGE.0, HEAD_PAN_RANGE.1),
            tilt_rad: self.tilt_rad.clamp(HEAD_TILT_RANGE.0, HEAD_TILT_RANGE.1),
        }
    }

    /// `head_camera_depth_optical_frame` in `base_link`.
    pub fn depth_optical_in_base(self) -> Isometry3<f64> {
        let j = self.clamped();
        let torso = translation(TORSO_LIFT_ORIGIN) * translation([0.0, 0.0, j.torso_lift_m]);
        let pan = translation(HEAD_PAN_ORIGIN) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), j.pan_rad);
        let tilt = translation(HEAD_TILT_ORIGIN) * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), j.tilt_rad);
        let camera = translation(HEAD_CAMERA_ORIGIN) * translation(HEAD_CAMERA_DEPTH_ORIGIN);
        // rpy (-π/2, 0, -π/2): optical z forward, x right, y down.
        let optical = UnitQuaternion::from_euler_angles(-std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2);
        torso * pan * tilt * camera * Isometry3::from_parts(Translation3::identity(), optical)
    }

    /// The head pose that points the depth camera at `target` (in
    /// `base_link`) with the torso at `torso_lift_m`: repeated pan/tilt
    /// geometry corrects for the camera's offset from the joints.
    pub fn looking_at(target: Vector3<f64>, torso_lift_m: f64) -> Self {
        let mut pose = HeadPose { torso_lift_m, pan_rad: 0.0, tilt_rad: 0.0 };
        for _ in 0..20 {
            let cam = pose.depth_optical_in_base();
            let from = cam.translation.vector;
            let d = target - from;
            let pan = d.y.atan2(d.x);
            let tilt = (-d.z).atan2((d.x * d.x + d.y * d.y).sqrt());
            pose = HeadPose { torso_lift_m, pan_rad: pan, tilt_rad: tilt }.clamped();
        }
        pose
    }
}

/// Pinhole intrinsics of the depth image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// The head camera's depth image at full resolution.
    pub fn head_camera() -> Self {
        let fx = (DEPTH_WIDTH as f64 / 2.0) / (DEPTH_HFOV_RAD / 2.0).tan();
        Intrinsics { width: DEPTH_WIDTH, height: DEPTH_HEIGHT, fx, fy: fx, cx: (DEPTH_WIDTH as f64 - 1.0) / 2.0, cy: (DEPTH_HEIGHT as f64 - 1.0) / 2.0 }
    }

    /// The unit direction of pixel (u, v) in the optical frame.
    pub fn ray(&self, u: usize, v: usize) -> Vector3<f64> {
        Vector3::new((u as f64 - self.cx) / self.fx, (v as f64 - self.cy) / self.fy, 1.0).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_depth_camera_sits_on_the_head_and_looks_forward() {
        let pose = HeadPose { torso_lift_m: 0.0, pan_rad: 0.0, tilt_rad: 0.0 }.depth_optical_in_base();
        let p = pose.translation.vector;
        // Sum of the joint origins along the chain.
        assert!((p.x - (-0.086875 + 0.053125 + 0.14253 + 0.055)).abs() < 1e-9);
        assert!((p.y - 0.045).abs() < 1e-9);
        assert!((p.z - (0.37743 + 0.603001417713939 + 0.057999 + 0.0225)).abs() < 1e-9);
        // Optical z is base x (forward), optical x is base -y (right).
        let forward = pose.rotation * Vector3::z();
        let right = pose.rotation * Vector3::x();
        assert!((forward - Vector3::x()).norm() < 1e-9, "{forward}");
        assert!((right + Vector3::y()).norm() < 1e-9, "{right}");
    }

    #[test]
    fn looking_at_a_point_centres_it_in_the_image() {
        let target = Vector3::new(0.8, 0.2, 0.75);
        let pose = HeadPose::looking_at(target, 0.3);
        let cam = pose.depth_optical_in_base();
        let local = cam.inverse() * nalgebra::Point3::from(target);
        assert!(local.z > 0.0);
        // Within a pixel of the image centre.
        assert!((local.x / local.z).abs() < 2e-3 && (local.y / local.z).abs() < 2e-3, "{local}");
        let i = Intrinsics::head_camera();
        assert!((i.fx - 554.25).abs() < 0.1);
    }
}
