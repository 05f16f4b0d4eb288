//! `robot-agent bench-ik`: the protocol the TRAC-IK authors publish. Random
//! joint configurations within the limits, their forward-kinematics poses
//! as targets, the nominal seed, 1e-5 tolerance and a 5 ms timeout, from
//! `torso_lift_link` to `gripper_link`.

use std::time::Instant;

use serde::Serialize;

use robot_agent::motion::ik::{nominal_joints, IkConfig, IkSolver};
use robot_agent::motion::kinematics::forward;

#[derive(Debug, Clone, Serialize)]
pub struct IkBenchReport {
    pub samples: usize,
    pub successes: usize,
    pub success_rate: f64,
    pub mean_ms: f64,
    pub median_ms: f64,
    pub p99_ms: f64,
    pub mean_attempts: f64,
}

pub fn run(samples: usize, seed: u64) -> IkBenchReport {
    let mut sampler = IkSolver::new(IkConfig::default(), seed);
    let mut solver = IkSolver::new(IkConfig::default(), seed ^ 0x1c);
    let nominal = nominal_joints();
    let mut times = Vec::with_capacity(samples);
    let (mut successes, mut attempts) = (0usize, 0usize);
    for _ in 0..samples {
        let target = forward(&sampler.random_joints());
        let t = Instant::now();
        let result = solver.solve(&target, &nominal);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        if let Ok(s) = result {
            successes += 1;
            attempts += s.attempts;
        }
    }
    let mean_ms = times.iter().sum::<f64>() / samples.max(1) as f64;
    times.sort_by(f64::total_cmp);
    let at = |q: f64| times.get(((times.len() as f64 * q) as usize).min(times.len().saturating_sub(1))).copied().unwrap_or(0.0);
    IkBenchReport {
        samples,
        successes,
        success_rate: successes as f64 / samples.max(1) as f64,
        mean_ms,
        median_ms: at(0.5),
        p99_ms: at(0.99),
        mean_attempts: attempts as f64 / successes.max(1) as f64,
    }
}
