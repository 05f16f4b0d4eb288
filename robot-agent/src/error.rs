//! Errors of the agent library.

use fleet_link::LinkError;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum AgentError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("invalid configuration: {0}")]
    Config(String),
}

impl From<zenoh::Error> for AgentError {
    fn from(e: zenoh::Error) -> Self {
        AgentError::Zenoh(e.to_string())
    }
}
