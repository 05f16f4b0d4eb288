//! One query and its reply, written once: the get with its timeout, a short
//! grace for the reply to arrive, and the strict decode of the payload.

use std::time::Duration;

use protocol::keys::COORDINATOR_API;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{FromReply, Reply};
use protocol::{wire, Validate};
use serde::de::DeserializeOwned;

use crate::error::LinkError;

/// How long after the query's own timeout a reply may still arrive.
pub const REPLY_GRACE: Duration = Duration::from_millis(200);

/// Sends `payload` as a query on `key` and decodes the first reply as `T`.
/// No queryable on the key is [`LinkError::NoResponder`], silence until
/// `timeout` is [`LinkError::NoReply`].
pub async fn query<T: DeserializeOwned + Validate>(session: &zenoh::Session, key: &str, payload: Vec<u8>, timeout: Duration) -> Result<T, LinkError> {
    let replies = session.get(key).payload(payload).timeout(timeout).await?;
    let reply = match tokio::time::timeout(timeout + REPLY_GRACE, replies.recv_async()).await {
        Ok(Ok(reply)) => reply,
        // The reply channel closed with no reply: nobody serves the key.
        Ok(Err(_)) => return Err(LinkError::NoResponder(key.to_string())),
        Err(_) => return Err(LinkError::NoReply(timeout)),
    };
    let sample = reply.into_result().map_err(|e| match String::from_utf8_lossy(&e.payload().to_bytes()).into_owned() {
        // Zenoh's own answer when the query's timeout passes first.
        zenoh_timeout if zenoh_timeout == "Timeout" => LinkError::NoReply(timeout),
        other => LinkError::ErrorReply(other),
    })?;
    wire::decode_valid(&sample.payload().to_bytes()).map_err(|e| LinkError::BadReply(e.to_string()))
}

/// Sends one request to the coordinator and returns its reply, a refusal
/// (`Reply::Error`) as [`LinkError::Refused`]. A query that finds no
/// queryable (a coordinator still starting, or restarting) is retried every
/// 100 ms until `timeout` has passed. Requests are idempotent or guarded by
/// the coordinator (versions, ids), so a retry after a lost reply is
/// harmless.
pub async fn request_reply(session: &zenoh::Session, request: &Request, timeout: Duration) -> Result<Reply, LinkError> {
    request_reply_on(session, COORDINATOR_API, request, timeout).await
}

/// [`request_reply`] on another of the coordinator's API keys (a robot
/// asks on its own key, `shelf/<store>/robot/<robot>/api`).
pub async fn request_reply_on(session: &zenoh::Session, key: &str, request: &Request, timeout: Duration) -> Result<Reply, LinkError> {
    let deadline = tokio::time::Instant::now() + timeout;
    let payload = wire::encode(request);
    loop {
        let remaining = deadline.saturating_duration_since(tokio::time::Instant::now());
        if remaining.is_zero() {
            return Err(LinkError::NoReply(timeout));
        }
        match query::<Reply>(session, key, payload.clone(), remaining).await {
            Err(LinkError::NoResponder(_)) => tokio::time::sleep(Duration::from_millis(100).min(remaining)).await,
            Err(LinkError::NoReply(_)) => return Err(LinkError::NoReply(timeout)),
            Err(other) => return Err(other),
            Ok(Reply::Error { kind, message }) => return Err(LinkError::Refused { kind, message }),
            Ok(reply) => return Ok(reply),
        }
    }
}

/// [`request_reply`], typed by the reply the request calls for: any other
/// reply is [`LinkError::Unexpected`].
pub async fn request<T: FromReply>(session: &zenoh::Session, request: &Request, timeout: Duration) -> Result<T, LinkError> {
    request_on(session, COORDINATOR_API, request, timeout).await
}

/// [`request`] on another of the coordinator's API keys.
pub async fn request_on<T: FromReply>(session: &zenoh::Session, key: &str, request: &Request, timeout: Duration) -> Result<T, LinkError> {
    let reply = request_reply_on(session, key, request, timeout).await?;
    T::from_reply(reply).map_err(|other| LinkError::Unexpected(format!("{other:?}")))
}
