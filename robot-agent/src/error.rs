//! Errors of the agent library.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum AgentError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("no reply from the coordinator within {0:?}")]
    NoReply(std::time::Duration),
    #[error("bad reply from the coordinator: {0}")]
    BadReply(String),
    #[error("coordinator refused the request ({kind:?}): {message}")]
    Refused { kind: protocol::messages::coordinator_to_client::ErrorKind, message: String },
}

impl From<zenoh::Error> for AgentError {
    fn from(e: zenoh::Error) -> Self {
        AgentError::Zenoh(e.to_string())
    }
}
