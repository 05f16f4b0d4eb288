//! Zenoh session configurations for the fleet. Every session runs with
//! multicast and gossip scouting off, so it reaches only the endpoints it
//! is given, and with the link lease below, so a lost peer is noticed
//! within it.

use std::time::Duration;

use crate::error::LinkError;

/// The link lease (ms): a robot whose link is silent this long is lost.
pub const DEFAULT_LEASE_MS: u64 = 3000;
/// How long the router keeps trying a busy listen address at start.
pub const ROUTER_LISTEN_TIMEOUT_MS: u64 = 5000;

fn set(config: &mut zenoh::Config, key: &str, value: &str) -> Result<(), LinkError> {
    config.insert_json5(key, value).map_err(|e| LinkError::Config(format!("zenoh {key}: {e}")))
}

fn endpoint_list(endpoints: &[String]) -> String {
    serde_json::to_string(endpoints).expect("strings serialize")
}

fn no_scouting(config: &mut zenoh::Config) -> Result<(), LinkError> {
    set(config, "scouting/multicast/enabled", "false")?;
    set(config, "scouting/gossip/enabled", "false")
}

/// A client-mode configuration connecting to `endpoints` (e.g.
/// `tcp/127.0.0.1:7447`). With `connect_timeout` `None` it retries the
/// router forever, as robots do (they outlive coordinator restarts); tools
/// give up after the timeout.
pub fn client_config(endpoints: &[String], connect_timeout: Option<Duration>) -> Result<zenoh::Config, LinkError> {
    if endpoints.is_empty() {
        return Err(LinkError::Config("at least one --connect endpoint is needed".into()));
    }
    let mut config = zenoh::Config::default();
    set(&mut config, "mode", "\"client\"")?;
    set(&mut config, "connect/endpoints", &endpoint_list(endpoints))?;
    no_scouting(&mut config)?;
    set(&mut config, "transport/link/tx/lease", &DEFAULT_LEASE_MS.to_string())?;
    match connect_timeout {
        None => {
            set(&mut config, "connect/timeout_ms", "-1")?;
            set(&mut config, "connect/exit_on_failure", "false")?;
        }
        Some(t) => {
            set(&mut config, "connect/timeout_ms", &t.as_millis().max(1).to_string())?;
            set(&mut config, "connect/exit_on_failure", "true")?;
        }
    }
    Ok(config)
}

/// The coordinator's router configuration: listen on `listen`, connect to
/// nobody, and the lease `lease_ms`.
pub fn router_config(listen: &[String], lease_ms: u64) -> Result<zenoh::Config, LinkError> {
    let mut config = zenoh::Config::default();
    set(&mut config, "mode", "\"router\"")?;
    set(&mut config, "listen/endpoints", &endpoint_list(listen))?;
    set(&mut config, "connect/endpoints", "[]")?;
    no_scouting(&mut config)?;
    set(&mut config, "transport/link/tx/lease", &lease_ms.to_string())?;
    set(&mut config, "listen/timeout_ms", &ROUTER_LISTEN_TIMEOUT_MS.to_string())?;
    Ok(config)
}

/// Opens a client session to the coordinator, waiting for it as long as it
/// takes (robots).
pub async fn open_client(endpoints: &[String]) -> Result<zenoh::Session, LinkError> {
    Ok(zenoh::open(client_config(endpoints, None)?).await?)
}

/// Opens a client session, failing if the coordinator cannot be reached
/// within `timeout` (operator tools).
pub async fn open_client_within(endpoints: &[String], timeout: Duration) -> Result<zenoh::Session, LinkError> {
    let unreachable = || LinkError::Unreachable { endpoints: endpoints.join(", "), timeout };
    let config = client_config(endpoints, Some(timeout))?;
    match tokio::time::timeout(timeout + Duration::from_secs(1), zenoh::open(config)).await {
        // Zenoh's own message names its source file; say it plainly.
        Ok(Ok(session)) => Ok(session),
        Ok(Err(_)) | Err(_) => Err(unreachable()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configurations_build_and_refuse_an_empty_endpoint_list() {
        client_config(&["tcp/127.0.0.1:7447".into()], None).unwrap();
        client_config(&["tcp/127.0.0.1:7447".into()], Some(Duration::from_secs(1))).unwrap();
        router_config(&["tcp/127.0.0.1:7447".into()], DEFAULT_LEASE_MS).unwrap();
        assert!(matches!(client_config(&[], None), Err(LinkError::Config(_))));
    }
}
