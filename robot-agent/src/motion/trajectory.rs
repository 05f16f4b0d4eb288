//! Joint trajectories: the joint-space path through an action's poses,
//! time-parameterized within the joint velocity and acceleration limits, in
//! the form a `control_msgs/FollowJointTrajectory` controller takes (joint
//! names, and points with positions, velocities and time from start).
//!
//! Each segment between waypoints is a synchronized trapezoidal profile:
//! the slowest joint sets the segment's duration, every joint follows the
//! same normalized profile, and the arm stops at each waypoint (the
//! gripper acts there).

use serde::Serialize;

use super::kinematics::{ArmJoints, ARM_DOF, FETCH_ARM};

/// Acceleration used for every joint (rad/s²): the Fetch arm controller's
/// conservative default.
pub const JOINT_ACCELERATION: f64 = 1.5;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryPoint {
    pub time_from_start_s: f64,
    pub positions: ArmJoints,
    pub velocities: ArmJoints,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointTrajectory {
    pub joint_names: [&'static str; ARM_DOF],
    pub points: Vec<TrajectoryPoint>,
}

impl JointTrajectory {
    pub fn duration_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.time_from_start_s)
    }
}

/// A time-parameterized trajectory through `waypoints` at `speed` (0–1] of
/// the velocity limits, sampled `samples_per_segment` times per segment.
pub fn time_parameterize(waypoints: &[ArmJoints], speed: f64, samples_per_segment: usize) -> JointTrajectory {
    let speed = speed.clamp(0.01, 1.0);
    let samples = samples_per_segment.max(1);
    let joint_names = std::array::from_fn(|i| FETCH_ARM[i].name);
    let mut points = Vec::new();
    let Some(first) = waypoints.first() else { return JointTrajectory { joint_names, points } };
    points.push(TrajectoryPoint { time_from_start_s: 0.0, positions: *first, velocities: [0.0; ARM_DOF] });
    let mut t0 = 0.0;
    for pair in waypoints.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        // The segment's duration and its normalized profile: s(τ) from 0 to
        // 1 with peak rate v̂ and acceleration â, shared by all joints.
        let mut duration: f64 = 0.0;
        for i in 0..ARM_DOF {
            let d = (b[i] - a[i]).abs();
            duration = duration.max(trapezoid_time(d, FETCH_ARM[i].max_velocity * speed, JOINT_ACCELERATION));
        }
        if duration <= 0.0 {
            continue;
        }
        // Profile with a quarter of the time accelerating, a quarter braking:
        // peak rate 4/3 per duration, within every joint's limits since the
        // duration fits the slowest one's own trapezoid.
        let profile = Profile::new(duration);
        for k in 1..=samples {
            let tau = duration * k as f64 / samples as f64;
            let (s, ds) = profile.at(tau);
            let positions = std::array::from_fn(|i| a[i] + (b[i] - a[i]) * s);
            let velocities = std::array::from_fn(|i| (b[i] - a[i]) * ds);
            points.push(TrajectoryPoint { time_from_start_s: t0 + tau, positions, velocities });
        }
        t0 += duration;
    }
    JointTrajectory { joint_names, points }
}

/// Shortest time to move `distance` from rest to rest with peak speed
/// `v` and acceleration `a`, stretched so that the shared quarter-ramp
/// profile (peak 4/3 · distance / time, ramps of a quarter of the time)
/// stays within both.
fn trapezoid_time(distance: f64, v: f64, a: f64) -> f64 {
    if distance <= 0.0 {
        return 0.0;
    }
    // Peak rate 4d/(3T) ≤ v and ramp acceleration (4d/3T)/(T/4) ≤ a.
    let by_speed = 4.0 * distance / (3.0 * v);
    let by_accel = (16.0 * distance / (3.0 * a)).sqrt();
    by_speed.max(by_accel)
}

/// s(τ) on [0, T]: ramp up over T/4, cruise, ramp down over the last T/4.
struct Profile {
    t: f64,
    peak: f64,
}

impl Profile {
    fn new(t: f64) -> Self {
        // Area under the rate: peak · (T − T/4) = 1.
        Profile { t, peak: 4.0 / (3.0 * t) }
    }

    fn at(&self, tau: f64) -> (f64, f64) {
        let ramp = self.t / 4.0;
        let accel = self.peak / ramp;
        if tau <= ramp {
            (0.5 * accel * tau * tau, accel * tau)
        } else if tau <= self.t - ramp {
            (0.5 * self.peak * ramp + self.peak * (tau - ramp), self.peak)
        } else {
            let left = (self.t - tau).max(0.0);
            (1.0 - 0.5 * accel * left * left, accel * left)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectories_respect_the_velocity_limits_and_reach_each_waypoint() {
        let a = [0.0; ARM_DOF];
        let b = [1.0, -0.5, 2.0, 1.2, -1.0, 0.8, 3.0];
        let c = [0.2, 0.1, 0.0, 0.3, 0.0, -0.2, 0.0];
        let traj = time_parameterize(&[a, b, c], 1.0, 50);
        assert_eq!(traj.points.len(), 101);
        let mut last = -1.0;
        for p in &traj.points {
            assert!(p.time_from_start_s > last);
            last = p.time_from_start_s;
            for (i, v) in p.velocities.iter().enumerate() {
                assert!(v.abs() <= FETCH_ARM[i].max_velocity + 1e-9, "{} at {v}", FETCH_ARM[i].name);
            }
        }
        let at_b = &traj.points[50];
        assert!(at_b.positions.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9));
        assert!(at_b.velocities.iter().all(|v| v.abs() < 1e-9), "stops at the waypoint");
        let end = traj.points.last().unwrap();
        assert!(end.positions.iter().zip(&c).all(|(x, y)| (x - y).abs() < 1e-9));
        // The wrist roll's 3 rad at 2.268 rad/s bounds the first segment.
        assert!(traj.points[50].time_from_start_s >= 3.0 / 2.268);
    }

    #[test]
    fn half_speed_takes_at_least_as_long() {
        let w = [[0.0; ARM_DOF], [0.5; ARM_DOF]];
        assert!(time_parameterize(&w, 0.5, 10).duration_s() >= time_parameterize(&w, 1.0, 10).duration_s());
    }
}
