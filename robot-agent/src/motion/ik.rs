//! Inverse kinematics of the Fetch arm with joint limits: damped least
//! squares (Levenberg–Marquardt with an adaptive damping), joint limits
//! enforced by clamping each step, and random restarts inside the limits
//! when a descent stalls, until the tolerance is met or the time runs out.
//! The first attempt starts from the caller's seed (a demonstration's joint
//! angles), so nearby solutions come first.

use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Matrix3, SMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use super::kinematics::{forward_with_jacobian, joint_range, pose_error, ArmJoints, ARM_DOF, FETCH_ARM, GRIPPER_ORIGIN};

/// Solver settings; the defaults are the benchmark protocol's (TRAC-IK's:
/// 1e-5 tolerance, 5 ms timeout).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkConfig {
    /// Largest allowed component of the pose error (m and rad).
    pub tolerance: f64,
    pub timeout: Duration,
    /// Steps before an attempt counts as stalled and restarts.
    pub max_steps_per_attempt: usize,
    /// A cap on attempts besides the timeout: execution uses it so that
    /// what is reachable does not depend on how fast the machine (or the
    /// build) is.
    pub max_attempts: Option<usize>,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig { tolerance: 1e-5, timeout: Duration::from_millis(5), max_steps_per_attempt: 40, max_attempts: None }
    }
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum IkError {
    #[error("no joint configuration within limits reaches the pose ({attempts} attempts in {elapsed_ms:.2} ms, best error {best_error:.2e})")]
    NoSolution { attempts: usize, elapsed_ms: f64, best_error: f64 },
    #[error("the pose is {distance_m:.2} m from the shoulder, beyond the arm's {reach_m:.2} m")]
    OutOfReach { distance_m: f64, reach_m: f64 },
}

/// How far the wrist's flex joint can be from the shoulder's pan joint:
/// the links between them laid end to end. A pose puts that joint at a
/// fixed point (the wrist's roll and the gripper lie along its axis), so
/// a pose farther away has no solution and needs no search.
fn wrist_reach_m() -> f64 {
    FETCH_ARM[1..6].iter().map(|j| Vector3::from(j.origin).norm()).sum()
}

/// The wrist's flex joint placing `gripper_link` at `target`, and its
/// distance from the shoulder's pan joint (both in `torso_lift_link`).
fn wrist_distance_m(target_r: &Matrix3<f64>, target_p: &Vector3<f64>) -> f64 {
    let along = FETCH_ARM[6].origin[0] + GRIPPER_ORIGIN[0];
    let wrist = target_p - target_r * Vector3::x() * along;
    (wrist - Vector3::from(FETCH_ARM[0].origin)).norm()
}

/// `Err` when `target` (`gripper_link` in `torso_lift_link`) is out of
/// the arm's reach: what [`IkSolver::solve`] refuses without a search.
pub fn check_reach(target: &Isometry3<f64>) -> Result<(), IkError> {
    within_reach(target.rotation.to_rotation_matrix().matrix(), &target.translation.vector)
}

/// `Err` without a search when `target` is out of the arm's reach.
fn within_reach(target_r: &Matrix3<f64>, target_p: &Vector3<f64>) -> Result<(), IkError> {
    let (distance_m, reach_m) = (wrist_distance_m(target_r, target_p), wrist_reach_m());
    if distance_m > reach_m + 1e-6 {
        return Err(IkError::OutOfReach { distance_m, reach_m });
    }
    Ok(())
}

/// A solution and what it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    pub joints: ArmJoints,
    pub attempts: usize,
    pub steps: usize,
}

/// The joint-limited solver; owns the restart generator so runs are
/// reproducible from its seed.
#[derive(Debug, Clone)]
pub struct IkSolver {
    pub config: IkConfig,
    rng: ChaCha8Rng,
}

impl IkSolver {
    pub fn new(config: IkConfig, seed: u64) -> Self {
        IkSolver { config, rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// Joints placing `gripper_link` at `target` (in `torso_lift_link`).
    pub fn solve(&mut self, target: &Isometry3<f64>, seed: &ArmJoints) -> Result<IkSolution, IkError> {
        let start = Instant::now();
        let target_r: Matrix3<f64> = *target.rotation.to_rotation_matrix().matrix();
        let target_p: Vector3<f64> = target.translation.vector;
        within_reach(&target_r, &target_p)?;
        let mut q = clamp(*seed);
        let (mut attempts, mut steps, mut best_error) = (1usize, 0usize, f64::INFINITY);
        loop {
            match self.descend(&mut q, &target_r, &target_p, &mut steps) {
                Ok(()) => return Ok(IkSolution { joints: wrap(q), attempts, steps }),
                Err(error) => best_error = best_error.min(error),
            }
            if start.elapsed() >= self.config.timeout || self.config.max_attempts.is_some_and(|m| attempts >= m) {
                return Err(IkError::NoSolution { attempts, elapsed_ms: start.elapsed().as_secs_f64() * 1e3, best_error });
            }
            attempts += 1;
            q = self.random_joints();
        }
    }

    /// Up to `count` distinct solutions (the seeded one, then restarts),
    /// those farthest from the joint limits first: a pose reached mid-range
    /// leaves room for the moves that follow it.
    pub fn solutions(&mut self, target: &Isometry3<f64>, seed: &ArmJoints, count: usize) -> Result<Vec<ArmJoints>, IkError> {
        let first = self.solve(target, seed)?;
        let mut found = vec![first.joints];
        let start = Instant::now();
        for _ in 1..count.max(1) * 2 {
            if found.len() >= count || (self.config.max_attempts.is_none() && start.elapsed() >= self.config.timeout) {
                break;
            }
            let restart = self.random_joints();
            if let Ok(s) = self.solve(target, &restart) {
                let distinct = found.iter().all(|f| f.iter().zip(&s.joints).any(|(a, b)| (a - b).abs() > 0.2));
                if distinct {
                    found.push(s.joints);
                }
            }
        }
        found.sort_by(|a, b| limit_cost(a).total_cmp(&limit_cost(b)));
        Ok(found)
    }

    /// Joints near `seed` placing the gripper at `target`: one long descent
    /// from the seed, no restarts, for the small steps of a straight move
    /// (a restart could land on another branch and swing the arm).
    pub fn solve_near(&mut self, target: &Isometry3<f64>, seed: &ArmJoints) -> Result<IkSolution, IkError> {
        let start = Instant::now();
        let target_r: Matrix3<f64> = *target.rotation.to_rotation_matrix().matrix();
        let target_p: Vector3<f64> = target.translation.vector;
        within_reach(&target_r, &target_p)?;
        let mut q = clamp(*seed);
        let mut steps = 0;
        let long = IkSolver { config: IkConfig { max_steps_per_attempt: self.config.max_steps_per_attempt * 5, ..self.config }, rng: self.rng.clone() };
        match long.descend(&mut q, &target_r, &target_p, &mut steps) {
            Ok(()) => Ok(IkSolution { joints: wrap_near(q, seed), attempts: 1, steps }),
            Err(best_error) => Err(IkError::NoSolution { attempts: 1, elapsed_ms: start.elapsed().as_secs_f64() * 1e3, best_error }),
        }
    }

    /// Joints drawn uniformly within the limits.
    pub fn random_joints(&mut self) -> ArmJoints {
        std::array::from_fn(|i| {
            let (lo, hi) = joint_range(&FETCH_ARM[i]);
            self.rng.random_range(lo..=hi)
        })
    }

    /// One damped descent from `q`; Err(final error) when it stalls.
    fn descend(&self, q: &mut ArmJoints, target_r: &Matrix3<f64>, target_p: &Vector3<f64>, steps: &mut usize) -> Result<(), f64> {
        let (r, p, mut jacobian) = forward_with_jacobian(q);
        let mut error = pose_error(&r, &p, target_r, target_p);
        let mut norm = error.norm_squared();
        let mut damping = 1e-4;
        for _ in 0..self.config.max_steps_per_attempt {
            if error.amax() <= self.config.tolerance {
                return Ok(());
            }
            *steps += 1;
            let jjt: SMatrix<f64, 6, 6> = jacobian * jacobian.transpose() + SMatrix::<f64, 6, 6>::identity() * damping;
            let Some(cholesky) = jjt.cholesky() else {
                damping *= 10.0;
                continue;
            };
            let dq = jacobian.transpose() * cholesky.solve(&error);
            let mut next = *q;
            for i in 0..ARM_DOF {
                next[i] += dq[i];
            }
            let next = clamp(next);
            let (r, p, j) = forward_with_jacobian(&next);
            let e = pose_error(&r, &p, target_r, target_p);
            let n = e.norm_squared();
            if n < norm {
                *q = next;
                error = e;
                norm = n;
                jacobian = j;
                damping = (damping * 0.2).max(1e-9);
            } else {
                damping *= 8.0;
                if damping > 1e2 {
                    break;
                }
            }
        }
        if error.amax() <= self.config.tolerance {
            Ok(())
        } else {
            Err(error.amax())
        }
    }
}

/// Limited joints clamped into their limits.
pub fn clamp(mut q: ArmJoints) -> ArmJoints {
    for (v, joint) in q.iter_mut().zip(&FETCH_ARM) {
        if let Some((lo, hi)) = joint.limits {
            *v = v.clamp(lo, hi);
        }
    }
    q
}

/// Continuous joints wrapped into (−π, π].
pub fn wrap(mut q: ArmJoints) -> ArmJoints {
    use std::f64::consts::{PI, TAU};
    for (v, joint) in q.iter_mut().zip(&FETCH_ARM) {
        if joint.limits.is_none() {
            *v = (*v + PI).rem_euclid(TAU) - PI;
            if *v <= -PI {
                *v += TAU;
            }
        }
    }
    q
}

/// How close `q` is to its joint limits: the sum over the limited joints
/// of the squared offset from mid-range, in half-ranges.
pub fn limit_cost(q: &ArmJoints) -> f64 {
    q.iter().zip(&FETCH_ARM).filter_map(|(v, j)| j.limits.map(|(lo, hi)| ((v - (lo + hi) / 2.0) / ((hi - lo) / 2.0)).powi(2))).sum()
}

/// Continuous joints turned by whole turns to lie nearest `reference`.
pub fn wrap_near(mut q: ArmJoints, reference: &ArmJoints) -> ArmJoints {
    use std::f64::consts::TAU;
    for ((v, joint), r) in q.iter_mut().zip(&FETCH_ARM).zip(reference) {
        if joint.limits.is_none() {
            *v -= ((*v - r) / TAU).round() * TAU;
        }
    }
    q
}

/// The nominal seed of the benchmark protocol: the middle of each range.
pub fn nominal_joints() -> ArmJoints {
    std::array::from_fn(|i| {
        let (lo, hi) = joint_range(&FETCH_ARM[i]);
        (lo + hi) / 2.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::kinematics::forward;

    #[test]
    fn solutions_reach_the_pose_within_limits() {
        // A budget of attempts, not time: the outcome must not depend on how
        // loaded the machine is (the time limit only guards against a stall).
        let mut solver = IkSolver::new(IkConfig { timeout: Duration::from_secs(30), max_attempts: Some(1000), ..IkConfig::default() }, 1);
        let mut sampler = IkSolver::new(IkConfig::default(), 2);
        for _ in 0..200 {
            let truth = sampler.random_joints();
            let target = forward(&truth);
            let s = solver.solve(&target, &nominal_joints()).expect("a reachable pose is solved");
            let reached = forward(&s.joints);
            assert!((reached.translation.vector - target.translation.vector).amax() <= 1e-5);
            assert!(reached.rotation.angle_to(&target.rotation) <= 2e-5);
            for (v, joint) in s.joints.iter().zip(&FETCH_ARM) {
                let (lo, hi) = joint_range(joint);
                assert!(*v >= lo - 1e-12 && *v <= hi + 1e-12, "{} = {v}", joint.name);
            }
        }
    }

    #[test]
    fn an_unreachable_pose_is_an_error_not_a_hang() {
        // The attempt budget ends the search (the 30 s limit never should):
        // a pose within the links' reach, with the gripper pointing back
        // into the arm's own shoulder.
        let mut solver = IkSolver::new(IkConfig { timeout: Duration::from_secs(30), max_attempts: Some(50), ..IkConfig::default() }, 1);
        let inward = Isometry3::new(Vector3::new(0.0, 0.0, 0.35), Vector3::new(0.0, std::f64::consts::PI, 0.0));
        assert!(matches!(solver.solve(&inward, &nominal_joints()), Err(IkError::NoSolution { attempts: 50, .. })));
        // Out of the links' reach: refused without a search.
        let far = Isometry3::translation(3.0, 0.0, 0.0);
        assert!(matches!(solver.solve(&far, &nominal_joints()), Err(IkError::OutOfReach { .. })));
        assert!(matches!(solver.solve_near(&far, &nominal_joints()), Err(IkError::OutOfReach { .. })));
    }

    #[test]
    fn the_reach_bound_never_refuses_a_pose_the_arm_takes() {
        let mut sampler = IkSolver::new(IkConfig::default(), 7);
        for _ in 0..5000 {
            let pose = forward(&sampler.random_joints());
            let r = *pose.rotation.to_rotation_matrix().matrix();
            assert!(within_reach(&r, &pose.translation.vector).is_ok(), "{pose}");
        }
    }

    #[test]
    fn a_seed_at_the_answer_returns_it() {
        let q = [0.2, 0.3, -0.5, 1.0, 0.4, -0.6, 1.5];
        let mut solver = IkSolver::new(IkConfig::default(), 1);
        let s = solver.solve(&forward(&q), &q).unwrap();
        assert_eq!((s.attempts, s.steps), (1, 0));
        assert!(s.joints.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-12), "{:?}", s.joints);
    }
}
