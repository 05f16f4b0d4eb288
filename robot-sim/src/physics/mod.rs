//! The simulator's second fidelity: a rigid-body world on `rapier3d`, in
//! which a released item falls and settles as it will, a push acts through
//! contacts, and a grasp holds only what the pads' friction can. The
//! kinematic simulator (`super::body`) stays for the fleet tests that move
//! thousands of items; this one is for judging whether the actions work.
//!
//! - [`materials`]: mass, friction, restitution per product, with sources.
//! - [`world`]: [`PhysicsWorld`]: fixed boards, dynamic products, the
//!   fixed time step.
//! - [`gripper`]: the gripper as kinematic bodies and the friction grasp.
//! - [`scene_world`]: a simulated scene as a world, and the world's poses
//!   written back to it.

pub mod gripper;
pub mod materials;
pub mod scene_world;
pub mod world;

pub use materials::Material;
pub use world::{ItemId, PhysicsWorld, TIME_STEP_S};

#[cfg(test)]
mod tests;
