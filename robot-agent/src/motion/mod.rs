//! Fetch arm motion (paper Sec. III-E/F): kinematics, inverse kinematics
//! with joint limits, collision checks against the simulated world,
//! time-parameterized joint trajectories and the driver boundary.
//!
//! - [`kinematics`]: the torso and 7-DoF arm chain, forward kinematics and
//!   the Jacobian.
//! - [`ik`]: the joint-limited solver with restarts.
//! - [`collision`]: the arm as convex shapes, checked with parry3d.
//! - [`trajectory`]: time-parameterized joint trajectories.
//! - [`driver`]: the [`driver::ArmDriver`] trait (the simulated Fetch is
//!   in [`crate::sim::fetch`]).
//! - [`actions`]: the standard demonstrated actions, landmark-relative.
//! - [`demonstration`]: kinesthetic demonstrations, their poses assigned
//!   to the nearest landmark (or reassigned), into actions.
//! - [`execute`]: perceive, next slot, landmark-shifted actions, plan, run.
//! - [`bench`]: `robot-agent bench-ik`, the TRAC-IK authors' protocol.
//! - [`tasks_bench`]: `robot-agent bench-tasks`, Table II end to end.

pub mod actions;
pub mod bench;
pub mod collision;
pub mod demonstration;
pub mod driver;
pub mod execute;
pub mod ik;
pub mod kinematics;
pub mod tasks_bench;
pub mod trajectory;
