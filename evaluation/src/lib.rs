//! Evaluation, never on the robot's runtime path: the benchmarks and
//! figures the `evaluation` binary's `bench-*`, `strategies` and
//! `sim-scene` commands print. They run the robot's own pipeline
//! (`robot-agent`) on the simulator (`robot-sim`), or over ROS
//! (`robot-ros`, feature `ros`).
//!
//! - [`tasks`]: the eight benchmark tasks of the paper's Table II.
//! - [`tasks_bench`]: `bench-tasks`, Table II end to end (teach,
//!   demonstrate, execute, check).
//! - [`fleet_path`]: each Table II run as a job through a coordinator and
//!   a robot agent, the path a store's robot takes.
//! - [`journeys`]: `bench-journeys`, arrangements taught through the HTTP
//!   teach API, then scheduled and run (teach to run).
//! - [`task_outcome`]: the checks of a finished run and the kinds of
//!   failure the bench counts.
//! - [`perception_bench`]: `bench-perception`, the pipeline on simulated
//!   frames of every task against the scene's truth.
//! - [`handled_bench`]: its handled products (mugs, jugs, bottles), each
//!   to be seen as one object from 0.5 to 1.2 m.
//! - [`labels_bench`]: its turned labels (0°, 90°, 180°, −90°), each label's
//!   yaw to be read from colour.
//! - [`ik_bench`]: `bench-ik`, the TRAC-IK authors' protocol.
//! - [`strategies`]: the ten teaching strategies of Sec. IV-A over a data
//!   set drawn from the prior (Fig. 5, Fig. 6).
//! - [`plot`]: the SVG figures of the teaching-strategy evaluation.

pub mod fleet_path;
pub mod handled_bench;
pub mod ik_bench;
pub mod journeys;
pub mod labels_bench;
pub mod perception_bench;
pub mod plot;
pub mod strategies;
pub mod task_outcome;
pub mod tasks;
pub mod tasks_bench;
#[cfg(feature = "ros")]
pub mod tasks_ros;
