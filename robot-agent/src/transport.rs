//! Zenoh plumbing shared by agents and tools: the client configuration and
//! the request/reply call to the coordinator's API queryable.

use std::time::Duration;

use protocol::keys::COORDINATOR_API;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::wire;

use crate::error::AgentError;

/// A client-mode configuration connecting to `endpoints` (e.g.
/// `tcp/127.0.0.1:7447`), with multicast scouting off so nothing leaves the
/// configured addresses, and a lease short enough that the coordinator sees a
/// lost robot within 3 s.
pub fn client_config(endpoints: &[String]) -> Result<zenoh::Config, AgentError> {
    client_config_with(endpoints, None)
}

/// [`client_config`] that gives up connecting after `connect_timeout`
/// (`None`: retry forever, as robots do; tools give up).
pub fn client_config_with(endpoints: &[String], connect_timeout: Option<Duration>) -> Result<zenoh::Config, AgentError> {
    if endpoints.is_empty() {
        return Err(AgentError::Config("at least one --connect endpoint is needed".into()));
    }
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config.insert_json5(key, &value).map_err(|e| AgentError::Config(format!("{key}: {e}")))
    };
    set(&mut config, "mode", "\"client\"".into())?;
    let list = serde_json::to_string(endpoints).map_err(|e| AgentError::Config(e.to_string()))?;
    set(&mut config, "connect/endpoints", list)?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    set(&mut config, "scouting/gossip/enabled", "false".into())?;
    set(&mut config, "transport/link/tx/lease", "3000".into())?;
    match connect_timeout {
        // Keep retrying the router forever: a robot outlives coordinator restarts.
        None => {
            set(&mut config, "connect/timeout_ms", "-1".into())?;
            set(&mut config, "connect/exit_on_failure", "false".into())?;
        }
        Some(t) => {
            set(&mut config, "connect/timeout_ms", t.as_millis().max(1).to_string())?;
            set(&mut config, "connect/exit_on_failure", "true".into())?;
        }
    }
    Ok(config)
}

/// Opens a client session to the coordinator, waiting for it as long as it
/// takes (robots).
pub async fn open_client(endpoints: &[String]) -> Result<zenoh::Session, AgentError> {
    Ok(zenoh::open(client_config(endpoints)?).await?)
}

/// Opens a client session, failing if the coordinator cannot be reached
/// within `timeout` (operator tools).
pub async fn open_client_within(endpoints: &[String], timeout: Duration) -> Result<zenoh::Session, AgentError> {
    zenoh::open(client_config_with(endpoints, Some(timeout))?)
        .await
        // Zenoh's message names its own source file; say it plainly.
        .map_err(|_| AgentError::Zenoh(format!("cannot reach the coordinator at {} within {timeout:?}", endpoints.join(", "))))
}

/// Sends one request to the coordinator and waits for its reply. A refusal
/// (`Reply::Error`) becomes [`AgentError::Refused`]. A query that finds no
/// queryable (a coordinator still starting, or restarting) ends at once with
/// no reply; it is retried every 100 ms until `timeout` has passed.
/// Requests are idempotent or guarded by the coordinator (versions, ids), so
/// a retry after a lost reply is harmless.
pub async fn request(session: &zenoh::Session, request: &Request, timeout: Duration) -> Result<Reply, AgentError> {
    let deadline = tokio::time::Instant::now() + timeout;
    let payload = wire::encode(request);
    loop {
        let remaining = deadline.saturating_duration_since(tokio::time::Instant::now());
        if remaining.is_zero() {
            return Err(AgentError::NoReply(timeout));
        }
        let replies = session.get(COORDINATOR_API).payload(payload.clone()).timeout(remaining).await?;
        let reply = match tokio::time::timeout(remaining + Duration::from_millis(200), replies.recv_async()).await {
            Ok(Ok(reply)) => reply,
            Ok(Err(_)) => {
                // No queryable answered: wait a little and ask again.
                tokio::time::sleep(Duration::from_millis(100).min(remaining)).await;
                continue;
            }
            Err(_) => return Err(AgentError::NoReply(timeout)),
        };
        let sample = reply.into_result().map_err(|e| AgentError::BadReply(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()))?;
        let reply: Reply = wire::decode_valid(&sample.payload().to_bytes()).map_err(|e| AgentError::BadReply(e.to_string()))?;
        return match reply {
            Reply::Error { kind, message } => Err(AgentError::Refused { kind, message }),
            other => Ok(other),
        };
    }
}
