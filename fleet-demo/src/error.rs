//! Errors of the demo.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum DemoError {
    #[error(transparent)]
    Coordinator(#[from] coordinator::CoordinatorError),
    #[error(transparent)]
    Link(#[from] fleet_link::LinkError),
    #[error("{0}")]
    Agent(String),
}
