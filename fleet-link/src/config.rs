//! Zenoh session configurations for the fleet. Every session runs with
//! multicast and gossip scouting off, so it reaches only the endpoints it
//! is given, and with the link lease below, so a lost peer is noticed
//! within it.

use std::path::Path;
use std::time::Duration;

use crate::credentials::Credentials;
use crate::error::LinkError;

/// The link lease (ms): a robot whose link is silent this long is lost.
/// The coordinator's `holder_lease_ms` (how long a job taken back from its
/// robot waits before another robot gets it) defaults to the same value:
/// one lease, named once.
pub const DEFAULT_LEASE_MS: u64 = 3000;
/// How long (ms) an agent trusts the coordinator's last confirmation that
/// it still holds its job attempt before it asks again and holds its arm
/// until the answer (fencing). A rule across processes: it must stay
/// below the coordinator's `holder_lease_ms`, so a robot cut off long
/// enough for its job to be handed on never places another item for it.
/// Both configurations check it when they load.
pub const DEFAULT_FENCE_PERIOD_MS: u64 = 1000;
/// How long the router keeps trying a busy listen address at start.
pub const ROUTER_LISTEN_TIMEOUT_MS: u64 = 5000;
/// Sessions the router admits at once: robots, operator tools and
/// dashboards. Zenoh's own default (1,000) would turn the thousand-and-first
/// robot of a large fleet away.
pub const ROUTER_MAX_SESSIONS: usize = 10_000;
/// How long (µs) a member's droppable message (a robot's periodic state)
/// waits for room in its link's transmit queue before Zenoh drops it.
/// Zenoh's default, 1 ms, is shorter than a busy 2-vCPU host can take to
/// schedule the transmit task: a robot among a thousand TLS links lost
/// about one state in 300,000 that way (bench-fleet --secure). 20 ms is a
/// fifth of a 10 Hz state period: a state is still dropped on a link that
/// really is congested, where the next one is worth more.
pub const MEMBER_WAIT_BEFORE_DROP_US: u64 = 20_000;
/// The longest wait between two tries of a chain router's lost link.
pub const CHAIN_RETRY_MAX_MS: u64 = 2_000;
/// Session handshakes the router runs at once (a whole fleet reconnecting
/// after a coordinator restart arrives together).
pub const ROUTER_ACCEPT_PENDING: usize = 1_000;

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

fn path_value(path: &Path) -> Result<String, LinkError> {
    let text = path.to_str().ok_or_else(|| LinkError::Config(format!("{}: not a UTF-8 path", path.display())))?;
    Ok(serde_json::to_string(text).expect("strings serialize"))
}

/// Mutual TLS on the link: the fleet CA as the only trusted root, and this
/// side's certificate and key (`listen_*` for the router, `connect_*` for a
/// member).
fn mutual_tls(config: &mut zenoh::Config, side: &str, ca: &Path, certificate: &Path, private_key: &Path) -> Result<(), LinkError> {
    set(config, "transport/link/tls/root_ca_certificate", &path_value(ca)?)?;
    set(config, &format!("transport/link/tls/{side}_certificate"), &path_value(certificate)?)?;
    set(config, &format!("transport/link/tls/{side}_private_key"), &path_value(private_key)?)?;
    set(config, "transport/link/tls/enable_mtls", "true")?;
    // A member checks that the router's certificate names the host it dialled.
    set(config, "transport/link/tls/verify_name_on_connect", "true")
}

/// The router's side of a secured link: its certificate and key, the fleet
/// CA, and the access control (Zenoh's `access_control` block) that admits
/// each member to its own keys.
pub struct RouterSecurity<'a> {
    pub ca: &'a Path,
    pub certificate: &'a Path,
    pub private_key: &'a Path,
    /// The CA's revocation list (PEM): a member whose certificate it names
    /// fails the TLS handshake, before any session opens.
    pub revocation_list: &'a Path,
    pub access_control: serde_json::Value,
}

/// The endpoint parameter the patched TLS link reads its revocation list
/// from (`vendor/zenoh-link-tls`, `TLS_REVOCATION_LIST_FILE`).
const REVOCATION_LIST_PARAMETER: &str = "revocation_list_file";

/// `endpoint` with the revocation list as a parameter of its own, for TLS
/// endpoints (Zenoh merges an endpoint's parameters into its link's
/// configuration).
fn with_revocation_list(endpoint: &str, list: &Path) -> Result<String, LinkError> {
    if !endpoint.starts_with("tls/") {
        return Ok(endpoint.to_string());
    }
    let path = list.to_str().ok_or_else(|| LinkError::Config(format!("{}: not UTF-8", list.display())))?;
    if path.contains([';', '=', '#', '?', '|']) {
        return Err(LinkError::Config(format!("{path}: a revocation list path may not hold ; = # ? or |")));
    }
    let separator = if endpoint.contains('#') { ';' } else { '#' };
    Ok(format!("{endpoint}{separator}{REVOCATION_LIST_PARAMETER}={path}"))
}

/// A client-mode configuration connecting to `endpoints` (e.g.
/// `tcp/127.0.0.1:7447`). With `connect_timeout` `None` it retries the
/// router forever, as robots do (they outlive coordinator restarts); tools
/// give up after the timeout.
///
/// With `credentials` the link is mutual TLS (`tls/` endpoints) as that
/// member; without, plain TCP (tests and a coordinator run without
/// security on loopback).
pub fn client_config(endpoints: &[String], connect_timeout: Option<Duration>, credentials: Option<&Credentials>) -> Result<zenoh::Config, LinkError> {
    if endpoints.is_empty() {
        return Err(LinkError::Config("at least one --connect endpoint is needed".into()));
    }
    let mut config = zenoh::Config::default();
    set(&mut config, "mode", "\"client\"")?;
    set(&mut config, "connect/endpoints", &endpoint_list(endpoints))?;
    no_scouting(&mut config)?;
    set(&mut config, "transport/link/tx/lease", &DEFAULT_LEASE_MS.to_string())?;
    set(&mut config, "transport/link/tx/queue/congestion_control/drop/wait_before_drop", &MEMBER_WAIT_BEFORE_DROP_US.to_string())?;
    if let Some(c) = credentials {
        mutual_tls(&mut config, "connect", &c.ca(), &c.certificate(), &c.private_key())?;
    }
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

/// The listening side of a secured router: its endpoints carrying the
/// revocation list, then mutual TLS and the access control.
fn secured_listen(config: &mut zenoh::Config, listen: &[String], security: Option<&RouterSecurity<'_>>) -> Result<(), LinkError> {
    let listen: Vec<String> = match security {
        Some(s) => listen.iter().map(|e| with_revocation_list(e, s.revocation_list)).collect::<Result<_, _>>()?,
        None => listen.to_vec(),
    };
    set(config, "listen/endpoints", &endpoint_list(&listen))?;
    if let Some(s) = security {
        mutual_tls(config, "listen", s.ca, s.certificate, s.private_key)?;
        set(config, "access_control", &s.access_control.to_string())?;
    }
    Ok(())
}

/// The coordinator's router configuration: listen on `listen`, connect to
/// nobody, and the lease `lease_ms`; with `security`, mutual TLS and access
/// control.
pub fn router_config(listen: &[String], lease_ms: u64, security: Option<&RouterSecurity<'_>>) -> Result<zenoh::Config, LinkError> {
    let mut config = zenoh::Config::default();
    set(&mut config, "mode", "\"router\"")?;
    secured_listen(&mut config, listen, security)?;
    set(&mut config, "connect/endpoints", "[]")?;
    no_scouting(&mut config)?;
    set(&mut config, "transport/link/tx/lease", &lease_ms.to_string())?;
    set(&mut config, "listen/timeout_ms", &ROUTER_LISTEN_TIMEOUT_MS.to_string())?;
    set(&mut config, "transport/unicast/max_sessions", &ROUTER_MAX_SESSIONS.to_string())?;
    set(&mut config, "transport/unicast/accept_pending", &ROUTER_ACCEPT_PENDING.to_string())?;
    Ok(config)
}

/// A site's chain router: listens on `listen` (headquarters), links to the
/// routers at `connect` (a store: headquarters' router over the WAN) and
/// keeps trying them for as long as it runs, so a link cut for hours
/// comes back on its own, within [`CHAIN_RETRY_MAX_MS`].
///
/// Secured, the listening side takes `security` (mutual TLS with the
/// chain's CA, the revocation list, and access control admitting each site
/// to its own keys) and the linking side `credentials` (the site's bundle);
/// `tls/` endpoints then. Without them, plain `tcp/` (the WAN link's
/// protection is then the deployment's: a VPN or tunnel).
pub fn chain_router_config(
    listen: &[String],
    connect: &[String],
    lease_ms: u64,
    security: Option<&RouterSecurity<'_>>,
    credentials: Option<&Credentials>,
) -> Result<zenoh::Config, LinkError> {
    if listen.is_empty() && connect.is_empty() {
        return Err(LinkError::Config("a chain router needs an endpoint to listen on or one to link to".into()));
    }
    let mut config = zenoh::Config::default();
    set(&mut config, "mode", "\"router\"")?;
    secured_listen(&mut config, listen, security)?;
    set(&mut config, "connect/endpoints", &endpoint_list(connect))?;
    set(&mut config, "connect/timeout_ms", "-1")?;
    set(&mut config, "connect/exit_on_failure", "false")?;
    // A lost WAN link is tried again every 2 s at most (Zenoh's default
    // backs off to 4 s): one connection attempt a second or two is nothing
    // on a WAN, and a store is back in step sooner.
    set(&mut config, "connect/retry", &format!("{{ period_init_ms: 500, period_max_ms: {CHAIN_RETRY_MAX_MS}, period_increase_factor: 2 }}"))?;
    no_scouting(&mut config)?;
    set(&mut config, "transport/link/tx/lease", &lease_ms.to_string())?;
    if let Some(c) = credentials {
        mutual_tls(&mut config, "connect", &c.ca(), &c.certificate(), &c.private_key())?;
    }
    Ok(config)
}

/// Opens a client session to the coordinator, waiting for it as long as it
/// takes (robots).
pub async fn open_client(endpoints: &[String], credentials: Option<&Credentials>) -> Result<zenoh::Session, LinkError> {
    Ok(zenoh::open(client_config(endpoints, None, credentials)?).await?)
}

/// Opens a client session, failing if the coordinator cannot be reached
/// within `timeout` (operator tools).
pub async fn open_client_within(endpoints: &[String], timeout: Duration, credentials: Option<&Credentials>) -> Result<zenoh::Session, LinkError> {
    let unreachable = || LinkError::Unreachable { endpoints: endpoints.join(", "), timeout };
    let config = client_config(endpoints, Some(timeout), credentials)?;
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
        client_config(&["tcp/127.0.0.1:7447".into()], None, None).unwrap();
        client_config(&["tcp/127.0.0.1:7447".into()], Some(Duration::from_secs(1)), None).unwrap();
        router_config(&["tcp/127.0.0.1:7447".into()], DEFAULT_LEASE_MS, None).unwrap();
        chain_router_config(&[], &["tcp/127.0.0.1:7448".into()], DEFAULT_LEASE_MS, None, None).unwrap();
        assert!(matches!(chain_router_config(&[], &[], DEFAULT_LEASE_MS, None, None), Err(LinkError::Config(_))));
        assert!(matches!(client_config(&[], None, None), Err(LinkError::Config(_))));
    }

    #[test]
    fn tls_listeners_carry_the_revocation_list() {
        let list = Path::new("/data/pki/revoked.crl");
        assert_eq!(with_revocation_list("tls/127.0.0.1:7447", list).unwrap(), "tls/127.0.0.1:7447#revocation_list_file=/data/pki/revoked.crl");
        assert_eq!(with_revocation_list("tls/[::1]:7447#a=b", list).unwrap(), "tls/[::1]:7447#a=b;revocation_list_file=/data/pki/revoked.crl");
        assert_eq!(with_revocation_list("tcp/127.0.0.1:7447", list).unwrap(), "tcp/127.0.0.1:7447");
        assert!(with_revocation_list("tls/127.0.0.1:7447", Path::new("/a;b")).is_err());
    }

    #[test]
    fn members_wait_for_room_before_dropping_a_state() {
        let config = client_config(&["tcp/127.0.0.1:7447".into()], None, None).unwrap();
        let wait = config.get_json("transport/link/tx/queue/congestion_control/drop/wait_before_drop").unwrap();
        assert_eq!(wait, MEMBER_WAIT_BEFORE_DROP_US.to_string());
    }
}
