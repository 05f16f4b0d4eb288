//! Fetch arm motion (paper Sec. III-E/F): kinematics, inverse kinematics
//! with joint limits, collision checks against the simulated world,
//! time-parameterized joint trajectories and the driver boundary.
//!
//! - [`kinematics`]: the torso and 7-DoF arm chain, forward kinematics and
//!   the Jacobian.
//! - [`ik`]: the joint-limited solver with restarts.
//! - [`bench`]: `robot-agent bench-ik`, the TRAC-IK authors' protocol.

pub mod bench;
pub mod ik;
pub mod kinematics;
