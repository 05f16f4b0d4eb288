//! Fetch arm motion (paper Sec. III-E/F): kinematics, inverse kinematics
//! with joint limits, collision checks against the planning scene,
//! planning, time-parameterized joint trajectories, and the
//! landmark-relative actions. Everything here talks to the robot only
//! through [`crate::devices`].
//!
//! - [`kinematics`]: the torso and 7-DoF arm chain, forward kinematics and
//!   the Jacobian.
//! - [`ik`]: the joint-limited solver with restarts.
//! - [`collision`]: the arm as convex shapes, checked with parry3d.
//! - [`plan`]: one action's collision-free joint plan.
//! - [`trajectory`]: time-parameterized joint trajectories.
//! - [`actions`]: the standard demonstrated actions, landmark-relative.
//! - [`demonstration`]: kinesthetic demonstrations, their poses assigned
//!   to the nearest landmark (or reassigned), into actions.
//! - [`execute`]: landmarks, stances and running a plan on the drivers.

pub mod actions;
pub mod collision;
pub mod demonstration;
pub mod execute;
pub mod ik;
pub mod kinematics;
pub mod plan;
pub mod trajectory;
