//! Persistence for the coordinator: shelf programs (every version kept),
//! restocking jobs with their state history, and robot records.
//!
//! The [`Storage`] trait (not "store": a store here is a retail store) has two
//! backends with the same behaviour, checked by
//! the same tests: [`MemoryStorage`] for tests and tools, and [`SledStorage`], a
//! sled database in a folder, for the coordinator. Writes of programs and
//! jobs are flushed to disk before they return, so anything the coordinator
//! acknowledges survives a crash; a group-commit handle
//! (`SledStorage::group_commit`) returns at once and leaves the flush to
//! `Storage::sync`, for a caller that holds its acknowledgements until
//! `Storage::durable_generation` covers them (the coordinator's loop).
//!
//! Layout:
//! - [`Storage`] and [`StorageError`]: the interface and its errors.
//! - [`access`]: link credentials, API tokens and the audit log
//!   ([`AccessStorage`], a supertrait of [`Storage`]).
//! - [`chain`]: what a site keeps of the chain's other sites (adopted
//!   versions, siblings, prior counts; [`ChainStorage`], a supertrait).
//! - [`memory`]: the in-memory backend.
//! - [`sled_store`]: the sled backend and its on-disk format.
//! - [`integrity`]: record checksums and the generation witness that make
//!   a damaged or rolled-back store refuse to open.
//! - `legacy`: records in the layouts of earlier versions.
//! - [`verify`]: checking every record (`coordinator store verify`).
//! - [`backup`]: online backups and restore.

pub mod access;
pub mod backup;
pub mod chain;
pub mod integrity;
mod legacy;
mod memory;
mod sled_access;
mod sled_chain;
mod sled_store;
pub mod verify;

pub use access::{AccessStorage, StoredToken};
pub use backup::BackupSummary;
pub use chain::ChainStorage;
pub use integrity::OpenVerdict;
pub use memory::MemoryStorage;
pub use sled_store::{OpenOptions, SledStorage, STORE_FORMAT};

use protocol::{JobId, JobRecord, ProgramId, ProgramRef, ReachReport, RobotId, RobotState, ShelfProgram, ShelfRecord};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StorageError {
    #[error("cannot open the store at {path}: {reason}")]
    Open { path: String, reason: String },
    #[error("{path} holds a database that is not a shelf-fleet store ({found})")]
    Foreign { path: String, found: String },
    #[error("the store at {path} is damaged or older than what was acknowledged: {reason}; {advice}", advice = integrity::DAMAGE_ADVICE)]
    Damaged { path: String, reason: String },
    #[error("{0}")]
    Unsupported(&'static str),
    #[error("storage failure: {0}")]
    Io(String),
    #[error("corrupt record {key:?} in {tree}: {reason}")]
    Corrupt { tree: &'static str, key: String, reason: String },
    #[error("program {id} version {version} already exists")]
    VersionExists { id: ProgramId, version: u32 },
    #[error("program {id}: next version must be {expected}, got {got}")]
    VersionGap { id: ProgramId, expected: u32, got: u32 },
    #[error("invalid record: {0}")]
    Invalid(#[from] protocol::ValidationError),
}

impl From<sled::Error> for StorageError {
    fn from(e: sled::Error) -> Self {
        StorageError::Io(e.to_string())
    }
}

pub type Result<T> = std::result::Result<T, StorageError>;

/// What the coordinator persists. Every method is safe to call from several
/// threads; each write is atomic per record.
pub trait Storage: AccessStorage + ChainStorage + Send + Sync + 'static {
    /// Stores a new program version. Versions start at 1 and grow by one;
    /// an existing version is never overwritten.
    fn put_program(&self, program: &ShelfProgram) -> Result<()>;
    fn program(&self, id: &ProgramId, version: u32) -> Result<Option<ShelfProgram>>;
    fn latest_program(&self, id: &ProgramId) -> Result<Option<ShelfProgram>>;
    /// All versions of one program, oldest first.
    fn program_versions(&self, id: &ProgramId) -> Result<Vec<ShelfProgram>>;
    /// The newest version of every program, by id.
    fn latest_programs(&self) -> Result<Vec<ShelfProgram>>;
    /// Keeps the robot's reach check of a taught program version beside
    /// it (replacing an earlier one).
    fn put_reach(&self, program: &ProgramRef, report: &ReachReport) -> Result<()>;
    /// The reach check of a program version, if it was taught on a robot.
    fn reach(&self, program: &ProgramRef) -> Result<Option<ReachReport>>;

    /// Inserts or replaces a job record (durable on return).
    fn put_job(&self, record: &JobRecord) -> Result<()>;
    fn job(&self, id: &JobId) -> Result<Option<JobRecord>>;
    /// Every job, by id.
    fn jobs(&self) -> Result<Vec<JobRecord>>;
    /// A number never returned before, across restarts: job ids come from it.
    fn next_job_number(&self) -> Result<u64>;

    /// Inserts or replaces a robot record. Not flushed on its own: robot
    /// state is re-published by the robot every period.
    fn put_robot(&self, state: &RobotState) -> Result<()>;
    fn robot(&self, id: &RobotId) -> Result<Option<RobotState>>;
    fn robots(&self) -> Result<Vec<RobotState>>;

    /// Inserts or replaces a shelf record. Not flushed on its own: it is
    /// derived from job reports, and written before the job write whose
    /// flush makes both durable.
    fn put_shelf(&self, shelf: &ShelfRecord) -> Result<()>;
    /// Every shelf record, in location order.
    fn shelves(&self) -> Result<Vec<ShelfRecord>>;
    /// Forgets a shelf record (one a cancelled job made and nothing saw)
    /// and its history.
    fn remove_shelf(&self, id: &protocol::ShelfId) -> Result<()>;
    /// Replaces a shelf's fill history; not flushed on its own, like
    /// [`Storage::put_shelf`].
    fn put_shelf_history(&self, history: &protocol::ShelfHistory) -> Result<()>;
    /// A shelf's fill history, if it has one.
    fn shelf_history(&self, id: &protocol::ShelfId) -> Result<Option<protocol::ShelfHistory>>;

    /// Sets a store's layout, replacing the one it had (durable on return).
    fn put_layout(&self, layout: &protocol::StoreLayout) -> Result<()>;
    /// Every store's layout, by store.
    fn layouts(&self) -> Result<Vec<protocol::StoreLayout>>;

    /// The number of acknowledged writes so far (see [`integrity`]); on a
    /// group-commit handle, of writes applied (see [`Storage::sync`]).
    fn generation(&self) -> u64;
    /// Writes up to this generation are on disk. A store that flushes each
    /// write before it returns is always durable to its generation.
    fn durable_generation(&self) -> u64 {
        self.generation()
    }
    /// Makes every write applied so far durable (one flush for them all)
    /// and returns the durable generation.
    fn sync(&self) -> Result<u64> {
        self.flush()?;
        Ok(self.generation())
    }
    /// Bytes the store takes on disk (0 in memory).
    fn size_on_disk(&self) -> u64;
    /// Writes a consistent backup to `dest` while serving.
    fn backup(&self, dest: &std::path::Path) -> Result<BackupSummary> {
        let _ = dest;
        Err(StorageError::Unsupported("this store keeps no files to back up"))
    }
    /// Records that could not be decoded and were skipped by listings.
    fn corrupt_records(&self) -> u64;
    /// Makes every earlier write durable.
    fn flush(&self) -> Result<()>;
}

/// Checks the version rule shared by both backends.
pub(crate) fn check_next_version(id: &ProgramId, latest: Option<u32>, version: u32) -> Result<()> {
    let expected = latest.map_or(1, |v| v + 1);
    match latest {
        Some(v) if version <= v => Err(StorageError::VersionExists { id: id.clone(), version }),
        _ if version != expected => Err(StorageError::VersionGap { id: id.clone(), expected, got: version }),
        _ => Ok(()),
    }
}
