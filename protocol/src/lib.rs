//! Domain and wire types of shelf-fleet, defined once for every crate.
//!
//! A *shelf program* is what a store clerk teaches a Fetch robot: the product,
//! the goal arrangement τ of the paper (Sec. III-B) and the demonstrated
//! landmark-relative actions. The coordinator keeps programs and restocking
//! jobs; robot agents fetch programs, run jobs and report progress. Everything
//! that crosses a process boundary is declared here and encoded with
//! [`wire::encode`] / [`wire::decode`].
//!
//! Layout:
//! - [`ids`]: validated identifiers (robot, store, job, program, access name).
//! - [`access`]: API roles and tokens, link credentials and the audit log.
//! - [`arrangement`]: τ = (rows, columns, stacks, gaps) plus the extensions
//!   (continuous gaps, off-grid, interleaved, label orientation) and the slot
//!   geometry that turns an arrangement into poses on a shelf.
//! - [`energy`]: what driving and items cost a battery.
//! - [`product`]: product shapes and dimensions.
//! - [`program`]: shelf programs, actions, landmarks and gripper states.
//! - [`reach`]: which goal slots a program's actions reach, checked when
//!   it is taught, and where its actions come from.
//! - [`history`]: shelves' fill over time and the fleet's sampled series
//!   (store fill, items placed, robots' charge) for the dashboard's charts.
//! - [`job`]: restocking jobs, their states and history.
//! - [`robot`]: robot state as published by agents.
//! - [`shelf`]: shelf locations, their goal slots and what was last seen on
//!   them.
//! - [`site`]: a store at a glance (robots, open jobs, low shelves, last
//!   contact), per site of a chain.
//! - [`teach`]: the teaching vocabulary (placements, estimate, specifications,
//!   the view after each step) shared by robot, coordinator and dashboard.
//! - [`messages`]: messages grouped by direction.
//! - [`keys`]: the Zenoh key expressions, the only place they are spelled.
//! - [`wire`]: versioned postcard encoding with bounded, strict decoding.
//! - [`validate`]: the [`Validate`] trait every inbound message implements.
//! - [`samples`]: example values (a sample program, a fill job) for the
//!   benchmarks and tests of every crate.

pub mod access;
pub mod arrangement;
pub mod energy;
pub mod history;
pub mod ids;
pub mod job;
pub mod keys;
pub mod messages;
pub mod product;
pub mod program;
pub mod reach;
pub mod robot;
pub mod samples;
pub mod shelf;
pub mod site;
pub mod store_layout;
pub mod teach;
pub mod validate;
pub mod wire;

pub use access::{AuditEntry, AuditPage, CredentialRecord, Enrolment, IssuedToken, Member, Role, TokenInfo, MAX_AUDIT_PAGE};
pub use arrangement::{Arrangement, Gap, LabelOrientation, Layout, Rows, ShelfGeometry, Slot};
pub use energy::{EnergyModel, AISLE_PITCH_M};
pub use history::{FillPoint, FleetHistory, RobotSeries, ShelfHistory, StoreSeries, MAX_HISTORY_SAMPLES, MAX_SHELF_HISTORY};
pub use ids::{AccessName, JobId, ProgramId, RobotId, StoreId};
pub use job::{
    JobCause, JobOutcome, JobPage, JobQuery, JobRecord, JobSpec, JobState, JobStateKind, JobTransition, Quantity, RestockJob, ShelfLocation, SkippedSlot,
    MAX_JOB_PAGE,
};
pub use product::{Product, Shape};
pub use program::{Action, ActionStep, GripperState, Landmark, Primitive, ProgramRef, Provenance, ShelfProgram, TaughtGoal};
pub use reach::{ActionOrigin, ActionSource, LibraryAction, ReachReport, UnreachedSlot};
pub use robot::{Capabilities, Progress, RobotState, RobotStatus};
pub use shelf::{SeenBy, ShelfAttention, ShelfId, ShelfOrder, ShelfPage, ShelfQuery, ShelfRecord, Urgency, MAX_SHELF_PAGE};
pub use site::{ChainConflict, ChainPeer, ChainStatus, SiteSummary, MAX_CHAIN_LIST, MAX_SITES};
pub use store_layout::{AisleLayout, BayLayout, BoardLayout, LayoutSummary, NotInLayout, StoreLayout, UrgencyCounts};
pub use validate::{Validate, ValidationError};
pub use wire::{decode, decode_valid, encode, WireError, MAX_MESSAGE_BYTES, PROTOCOL_VERSION};

/// Milliseconds since the Unix epoch: the one time base on the wire.
pub type TimestampMs = u64;

/// Microseconds since the Unix epoch.
pub fn now_us() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0)
}

/// The current wall-clock time in [`TimestampMs`].
pub fn now_ms() -> TimestampMs {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis() as u64).unwrap_or(0)
}
