//! Errors of the coordinator library.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum CoordinatorError {
    #[error("configuration: {0}")]
    Config(String),
    // Transparent: the storage error names its folder and what to do, and
    // error reports print each cause once.
    #[error(transparent)]
    Storage(#[from] skill_store::StorageError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Link(#[from] fleet_link::LinkError),
    #[error("bundle: {0}")]
    Bundle(String),
    /// A request that contradicts what is there (a robot id enrolled in
    /// another store).
    #[error("{0}")]
    Conflict(String),
}

impl From<zenoh::Error> for CoordinatorError {
    fn from(e: zenoh::Error) -> Self {
        CoordinatorError::Zenoh(e.to_string())
    }
}
