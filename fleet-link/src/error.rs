//! Errors of the fleet link.

use std::time::Duration;

use protocol::messages::coordinator_to_client::ErrorKind;
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum LinkError {
    #[error("invalid link configuration: {0}")]
    Config(String),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("cannot reach the coordinator at {endpoints} within {timeout:?}")]
    Unreachable { endpoints: String, timeout: Duration },
    /// Nobody answered within the timeout.
    #[error("no reply within {0:?}")]
    NoReply(Duration),
    /// No queryable serves the key (a peer that is offline or starting).
    #[error("nothing answers on {0}")]
    NoResponder(String),
    /// The peer answered with a Zenoh error reply.
    #[error("error reply: {0}")]
    ErrorReply(String),
    /// The reply did not decode or validate.
    #[error("malformed reply: {0}")]
    BadReply(String),
    /// The reply decoded but is not the one the request calls for.
    #[error("unexpected reply: {0}")]
    Unexpected(String),
    /// The coordinator refused the request.
    #[error("coordinator refused the request ({kind}): {message}")]
    Refused { kind: ErrorKind, message: String },
}

impl From<zenoh::Error> for LinkError {
    fn from(e: zenoh::Error) -> Self {
        LinkError::Zenoh(e.to_string())
    }
}
