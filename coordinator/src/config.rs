//! Coordinator configuration: the commented default file
//! `config/coordinator.json5` (embedded, and parsed in a test), overridable
//! from the command line, and the Zenoh router configuration built from it.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::CoordinatorError;

/// The default configuration file, with a comment on every key.
pub const DEFAULT_CONFIG_FILE: &str = include_str!("../config/coordinator.json5");

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoordinatorConfig {
    pub data_dir: PathBuf,
    /// The one store this coordinator serves (a store's own coordinator in
    /// a chain); `None`: every store.
    pub site: Option<String>,
    /// The chain link (programs and the prior shared with other sites);
    /// `None`: this coordinator shares with nobody.
    pub chain: Option<ChainConfig>,
    pub listen: Vec<String>,
    pub lease_ms: u64,
    pub max_attempts: u32,
    /// Most robots the registry holds (a bound on memory and on the
    /// store under a flood of made-up robots).
    pub max_robots: usize,
    pub assign_timeout_ms: u64,
    pub restart_grace_ms: u64,
    /// How long a job taken back from its robot waits before another robot
    /// gets it (the first may still act on its last confirmation).
    pub holder_lease_ms: u64,
    /// Most robots working in one aisle of a store at once.
    pub robots_per_aisle: usize,
    /// Charge a robot must still hold after a job and the drive back to
    /// the dock (0 to 1).
    pub battery_reserve: f32,
    /// An idle robot below this charge is sent to the dock (0 to 1).
    pub charge_below: f32,
    /// What driving and items cost a battery (the agents' model).
    pub energy: protocol::EnergyModel,
    /// An audit that finds a shelf filled below this ratio queues a fill
    /// job (0 to 1), unless the store has its own value below.
    pub restock_below: f32,
    /// Per store: `restock_below`.
    pub restock_below_by_store: std::collections::BTreeMap<String, f32>,
    /// Per store: audit every known shelf every this many minutes.
    pub audit_every_min_by_store: std::collections::BTreeMap<String, u64>,
    pub dispatch_period_ms: u64,
    /// The program library's bounds: distinct programs, and versions of
    /// one program; an upload, import or confirmation past them is refused.
    pub library_max_programs: usize,
    pub library_max_versions: u32,
    /// The largest program bundle an import may bring (its programs as
    /// JSON), at most [`crate::bundle::MAX_BUNDLE_BYTES`].
    pub library_max_bundle_bytes: usize,
    /// The charts' sampling period and how many samples they keep.
    pub history_interval_ms: u64,
    pub history_samples: usize,
    pub prior_strength: f64,
    /// How long a teaching step waits for the robot's answer.
    pub teach_timeout_ms: u64,
    /// Address of the HTTP API and dashboard (e.g. "127.0.0.1:8080";
    /// port 0 picks a free port); `None`: no HTTP.
    pub http: Option<String>,
    /// HTTPS for the API and dashboard: the certificate chain and private
    /// key (PEM files) the operator gives; `None`: plain HTTP.
    pub http_tls: Option<HttpTls>,
    /// The HTTP server's deadline for a request's headers (from the
    /// connection's start or the end of its last request) and for a TLS
    /// handshake, in milliseconds.
    pub http_header_timeout_ms: u64,
    /// Most HTTP connections open at once, and from one client address.
    pub http_max_connections: usize,
    pub http_connections_per_client: usize,
    /// How the fleet link is secured.
    pub link_security: LinkSecurity,
    /// The host names and addresses members dial, written into the
    /// router's certificate.
    pub tls_names: Vec<String>,
    /// Start on a store that is damaged or older than acknowledged
    /// (`serve --accept-rollback`): a decision for one start, never kept
    /// in a file.
    #[serde(skip)]
    pub accept_rollback: bool,
    /// A second witness of the store's acknowledged generation, outside
    /// the data folder (another disk): an older copy of the whole folder
    /// put back is refused at start. `None`: only the folder's own.
    pub witness_dir: Option<PathBuf>,
    /// Store layout files (JSON, as `coordinator layout import FILE`
    /// takes) set at every start, replacing those stores' layouts.
    pub layout_files: Vec<PathBuf>,
    /// Store layouts set at every start, for a coordinator embedded in a
    /// program (the demo, tests, benchmarks); never in a file.
    #[serde(skip)]
    pub layouts: Vec<protocol::StoreLayout>,
}

/// How a site links into its chain: a router of its own, separate from
/// the robots' link, that listens (headquarters) or links out (a store).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChainConfig {
    /// This site's name in the chain; `None`: the `site` it serves, else
    /// "hq".
    pub name: Option<String>,
    /// Endpoints the chain router listens on (headquarters: the WAN side).
    pub listen: Vec<String>,
    /// Chain routers to link to (a store: headquarters), retried for as
    /// long as the coordinator runs.
    pub connect: Vec<String>,
    /// How often the site announces its library's fingerprint.
    pub announce_ms: u64,
    /// How long a query to another site waits for its answer.
    pub query_timeout_ms: u64,
    /// A store's site credential (the folder `coordinator site enroll`
    /// wrote at headquarters), for `tls/` connect endpoints.
    pub credentials: Option<PathBuf>,
    /// Whether this site is a hub (headquarters: it hears every store's
    /// announcement, and stores keep in step with it); `None`: a site that
    /// listens is one. Set it where headquarters sits behind a `zenohd`
    /// and only connects.
    pub hub: Option<bool>,
}

impl ChainConfig {
    /// Whether this site is a hub.
    pub fn is_hub(&self) -> bool {
        self.hub.unwrap_or(!self.listen.is_empty())
    }
}

impl Default for ChainConfig {
    fn default() -> Self {
        ChainConfig { name: None, listen: Vec::new(), connect: Vec::new(), announce_ms: 2_000, query_timeout_ms: 5_000, credentials: None, hub: None }
    }
}

impl ChainConfig {
    fn check(&self) -> Result<(), String> {
        if let Some(name) = &self.name {
            protocol::StoreId::new(name.clone()).map_err(|e| format!("chain.name: {e}"))?;
        }
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err("chain: give listen (headquarters) or connect (a store), or no chain".into());
        }
        if let Some(e) = self.listen.iter().chain(&self.connect).find(|e| !e.starts_with("tcp/") && !e.starts_with("tls/")) {
            return Err(format!("chain: {e:?}: expected tcp/<host>:<port> or tls/<host>:<port>"));
        }
        if self.connect.iter().any(|e| e.starts_with("tls/")) && self.credentials.is_none() {
            return Err("chain.connect: tls/ endpoints need chain.credentials (the site's folder from `coordinator site enroll`)".into());
        }
        if !(100..=600_000).contains(&self.announce_ms) || !(100..=600_000).contains(&self.query_timeout_ms) {
            return Err(format!("chain.announce_ms ({}) and chain.query_timeout_ms ({}) must be 100..=600000", self.announce_ms, self.query_timeout_ms));
        }
        Ok(())
    }
}

/// The HTTP API's certificate and key.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HttpTls {
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

/// How the fleet link is secured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkSecurity {
    /// Mutual TLS with the fleet's CA and access control per member
    /// (`tls/` endpoints).
    Mtls,
    /// Plain TCP, no access control: only for a coordinator whose port no
    /// one else can reach (tests on loopback).
    None,
}

impl LinkSecurity {
    fn scheme(self) -> &'static str {
        match self {
            LinkSecurity::Mtls => "tls/",
            LinkSecurity::None => "tcp/",
        }
    }
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        CoordinatorConfig {
            accept_rollback: false,
            witness_dir: None,
            layout_files: Vec::new(),
            layouts: Vec::new(),
            data_dir: PathBuf::from("./shelf-data"),
            listen: vec!["tls/127.0.0.1:7447".into()],
            lease_ms: fleet_link::DEFAULT_LEASE_MS,
            max_attempts: 3,
            max_robots: 10_000,
            assign_timeout_ms: 10_000,
            restart_grace_ms: 5_000,
            holder_lease_ms: fleet_link::DEFAULT_LEASE_MS,
            robots_per_aisle: 1,
            battery_reserve: 0.15,
            charge_below: 0.25,
            energy: protocol::EnergyModel::default(),
            restock_below: 0.7,
            restock_below_by_store: Default::default(),
            audit_every_min_by_store: Default::default(),
            dispatch_period_ms: 100,
            library_max_programs: 10_000,
            library_max_versions: 1_000,
            library_max_bundle_bytes: 8 * 1024 * 1024,
            history_interval_ms: 60_000,
            history_samples: 1440,
            site: None,
            chain: None,
            prior_strength: 200.0,
            teach_timeout_ms: 3000,
            http: None,
            http_tls: None,
            http_header_timeout_ms: 10_000,
            http_max_connections: 4096,
            http_connections_per_client: 256,
            link_security: LinkSecurity::Mtls,
            tls_names: vec!["localhost".into(), "127.0.0.1".into()],
        }
    }
}

impl CoordinatorConfig {
    /// Parses a JSON5 configuration text and checks its values.
    pub fn from_json5(text: &str) -> Result<Self, CoordinatorError> {
        Self::parse(text).map_err(CoordinatorError::Config)
    }

    /// The layouts to set at start: [`Self::layouts`], then each of
    /// [`Self::layout_files`], read and checked.
    pub fn startup_layouts(&self) -> Result<Vec<protocol::StoreLayout>, CoordinatorError> {
        let mut layouts = self.layouts.clone();
        for path in &self.layout_files {
            let read = |e: String| CoordinatorError::Config(format!("layout_files: {}: {e}", path.display()));
            let text = std::fs::read_to_string(path).map_err(|e| read(e.to_string()))?;
            let layout: protocol::StoreLayout = serde_json::from_str(&text).map_err(|e| read(e.to_string()))?;
            protocol::Validate::validate(&layout).map_err(|e| read(e.to_string()))?;
            layouts.push(layout);
        }
        if let Some(site) = &self.site {
            if let Some(other) = layouts.iter().find(|l| l.store.as_str() != site) {
                return Err(CoordinatorError::Config(format!("layouts: store {} is not this site's (site {site})", other.store)));
            }
        }
        Ok(layouts)
    }

    pub fn from_file(path: &Path) -> Result<Self, CoordinatorError> {
        fleet_link::config_file::read_with(path, Self::parse).map_err(CoordinatorError::Config)
    }

    fn parse(text: &str) -> Result<Self, String> {
        let config: CoordinatorConfig = fleet_link::config_file::parse_json5(text)?;
        config.check().map_err(|e| match e {
            CoordinatorError::Config(m) => m,
            other => other.to_string(),
        })?;
        Ok(config)
    }

    pub fn check(&self) -> Result<(), CoordinatorError> {
        let bad = |m: String| Err(CoordinatorError::Config(m));
        if self.listen.is_empty() {
            return bad("listen: at least one endpoint".into());
        }
        let scheme = self.link_security.scheme();
        if let Some(e) = self.listen.iter().find(|e| !e.starts_with(scheme)) {
            return bad(format!("listen: {e:?}: link_security {:?} takes {scheme}<host>:<port> endpoints", self.link_security));
        }
        if let Some(tls) = &self.http_tls {
            if self.http.is_none() {
                return bad("http_tls: given without http (the address to serve HTTPS on)".into());
            }
            if let Some(missing) = [&tls.certificate, &tls.private_key].into_iter().find(|p| !p.is_file()) {
                return bad(format!("http_tls: {}: no such file", missing.display()));
            }
        }
        if self.link_security == LinkSecurity::Mtls && self.tls_names.is_empty() {
            return bad("tls_names: at least one host name or address for the router's certificate".into());
        }
        if !(500..=60_000).contains(&self.lease_ms) {
            return bad(format!("lease_ms: {} outside 500..=60000", self.lease_ms));
        }
        if !(1..=100).contains(&self.max_attempts) {
            return bad(format!("max_attempts: {} outside 1..=100", self.max_attempts));
        }
        if !(1..=100_000).contains(&self.max_robots) {
            return bad(format!("max_robots: {} outside 1..=100000", self.max_robots));
        }
        if let Some(site) = &self.site {
            if let Err(e) = protocol::StoreId::new(site.clone()) {
                return bad(format!("site: {e}"));
            }
        }
        if let Some(chain) = &self.chain {
            if let Err(e) = chain.check() {
                return bad(e);
            }
            if chain.listen.iter().any(|e| e.starts_with("tls/")) && self.link_security != LinkSecurity::Mtls {
                return bad("chain.listen: tls/ endpoints need link_security \"mtls\" (the fleet's CA signs the sites' credentials)".into());
            }
        }
        if !(10..=10_000).contains(&self.dispatch_period_ms) {
            return bad(format!("dispatch_period_ms: {} outside 10..=10000", self.dispatch_period_ms));
        }
        if !(1..=1_000_000).contains(&self.library_max_programs) || !(1..=1_000_000).contains(&self.library_max_versions) {
            return bad(format!(
                "library_max_programs ({}) and library_max_versions ({}) must be 1..=1000000",
                self.library_max_programs, self.library_max_versions
            ));
        }
        if !(64 * 1024..=crate::bundle::MAX_BUNDLE_BYTES).contains(&self.library_max_bundle_bytes) {
            return bad(format!("library_max_bundle_bytes: {} outside 65536..={}", self.library_max_bundle_bytes, crate::bundle::MAX_BUNDLE_BYTES));
        }
        if !(100..=600_000).contains(&self.http_header_timeout_ms) {
            return bad(format!("http_header_timeout_ms: {} outside 100..=600000", self.http_header_timeout_ms));
        }
        if !(1..=100_000).contains(&self.http_max_connections) || !(1..=self.http_max_connections).contains(&self.http_connections_per_client) {
            return bad(format!(
                "http_max_connections ({}) must be 1..=100000 and http_connections_per_client ({}) 1..=http_max_connections",
                self.http_max_connections, self.http_connections_per_client
            ));
        }
        if !(100..=3_600_000).contains(&self.history_interval_ms) {
            return bad(format!("history_interval_ms: {} outside 100..=3600000", self.history_interval_ms));
        }
        if !(1..=protocol::MAX_HISTORY_SAMPLES).contains(&self.history_samples) {
            return bad(format!("history_samples: {} outside 1..={}", self.history_samples, protocol::MAX_HISTORY_SAMPLES));
        }
        if !(self.prior_strength.is_finite() && (1.0..=1e6).contains(&self.prior_strength)) {
            return bad(format!("prior_strength: {} outside 1..=1000000", self.prior_strength));
        }
        if !(100..=60_000).contains(&self.teach_timeout_ms) {
            return bad(format!("teach_timeout_ms: {} outside 100..=60000", self.teach_timeout_ms));
        }
        if self.robots_per_aisle == 0 || self.robots_per_aisle > 1000 {
            return bad(format!("robots_per_aisle: {} outside 1..=1000", self.robots_per_aisle));
        }
        let policies = self.restock_below_by_store.iter().map(|(store, v)| (store.as_str(), *v));
        for (name, value) in
            [("battery_reserve", self.battery_reserve), ("charge_below", self.charge_below), ("restock_below", self.restock_below)].into_iter().chain(policies)
        {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return bad(format!("{name}: {value} is not a charge between 0 and 1"));
            }
        }
        if let Some((store, minutes)) = self.audit_every_min_by_store.iter().find(|(_, m)| !(1..=10_080).contains(*m)) {
            return bad(format!("audit_every_min_by_store.{store}: {minutes} outside 1..=10080 (a week)"));
        }
        if let Err(e) = protocol::Validate::validate(&self.energy) {
            return bad(format!("energy: {e}"));
        }
        if self.holder_lease_ms > 600_000 {
            return bad(format!("holder_lease_ms: {} above 600000", self.holder_lease_ms));
        }
        // The rule that spans processes: agents trust a confirmation of their
        // attempt for the fence period, so a job may pass to another robot
        // only after that has run out.
        if self.holder_lease_ms <= fleet_link::DEFAULT_FENCE_PERIOD_MS {
            return bad(format!(
                "holder_lease_ms: {} must exceed the agents' fence period ({} ms), or a robot cut off could still place an item for a job handed on",
                self.holder_lease_ms,
                fleet_link::DEFAULT_FENCE_PERIOD_MS
            ));
        }
        if self.assign_timeout_ms < 100 || self.restart_grace_ms > 600_000 {
            return bad("assign_timeout_ms must be ≥ 100 and restart_grace_ms ≤ 600000".into());
        }
        Ok(())
    }

    /// Replaces every `:0` port with a free port on that address, so tests
    /// and the demo can ask for "any port" and still tell agents where to
    /// connect. (Zenoh's own listener would take port 0, but reading the
    /// bound port back needs its unstable API.)
    pub fn resolve_free_ports(&mut self) -> Result<(), CoordinatorError> {
        let chain = self.chain.iter_mut().flat_map(|c| c.listen.iter_mut());
        for endpoint in self.listen.iter_mut().chain(chain) {
            let Some((scheme, addr)) = endpoint.split_once('/') else { continue };
            let Some(host) = addr.strip_suffix(":0") else { continue };
            let listener = std::net::TcpListener::bind((host, 0)).map_err(|e| CoordinatorError::Config(format!("{endpoint}: {e}")))?;
            let port = listener.local_addr().map_err(|e| CoordinatorError::Config(e.to_string()))?.port();
            *endpoint = format!("{scheme}/{host}:{port}");
        }
        Ok(())
    }

    /// The Zenoh router configuration: listen on `listen`, no multicast or
    /// gossip scouting (nothing reaches addresses we were not given), the
    /// configured lease, and the link's security.
    pub fn zenoh_config(&self, security: Option<&fleet_link::RouterSecurity<'_>>) -> Result<zenoh::Config, CoordinatorError> {
        Ok(fleet_link::router_config(&self.listen, self.lease_ms, security)?)
    }

    /// This site's name in the chain: `chain.name`, else the site served,
    /// else "hq".
    pub fn chain_site(&self) -> protocol::StoreId {
        let name = self.chain.as_ref().and_then(|c| c.name.clone()).or_else(|| self.site.clone());
        name.and_then(|n| protocol::StoreId::new(n).ok()).unwrap_or_else(|| protocol::StoreId::new("hq").expect("a valid id"))
    }

    /// Where the link's certificate authority and router credentials live.
    pub fn pki_dir(&self) -> PathBuf {
        self.data_dir.join("pki")
    }

    /// Where `serve` writes the credential its own host's tools use.
    pub fn admin_credentials_dir(&self) -> PathBuf {
        self.data_dir.join("credentials").join(crate::security::ADMIN_NAME)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_file_parses_to_the_built_in_defaults() {
        let parsed = CoordinatorConfig::from_json5(DEFAULT_CONFIG_FILE).unwrap();
        assert_eq!(parsed, CoordinatorConfig::default());
        parsed.zenoh_config(None).unwrap();
    }

    #[test]
    fn bad_config_is_a_clear_error() {
        for text in [
            "{ lease_ms: 1 }",
            "{ listen: [] }",
            "{ listen: [\"udp/1.2.3.4:5\"] }",
            "{ listen: [\"tcp/127.0.0.1:5\"] }",
            "{ link_security: \"none\", listen: [\"tls/127.0.0.1:5\"] }",
            "{ link_security: \"maybe\" }",
            "{ unknown_key: 1 }",
            "{ max_attempts: \"x\" }",
            "{ holder_lease_ms: 500 }",
            "{ chain: {} }",
            "{ chain: { connect: [\"udp/1.2.3.4:5\"] } }",
            "{ chain: { name: \"a/b\", listen: [\"tcp/127.0.0.1:5\"] } }",
            "not json",
        ] {
            let err = CoordinatorConfig::from_json5(text).unwrap_err();
            assert!(matches!(err, CoordinatorError::Config(_)), "{text}: {err}");
        }
    }

    #[test]
    fn port_zero_is_replaced_by_a_free_port() {
        let mut config = CoordinatorConfig { listen: vec!["tcp/127.0.0.1:0".into()], link_security: LinkSecurity::None, ..Default::default() };
        config.resolve_free_ports().unwrap();
        assert!(!config.listen[0].ends_with(":0"), "{:?}", config.listen);
    }
}
