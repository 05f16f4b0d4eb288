//! A store at a glance, as its coordinator reports it: what a chain's
//! headquarters shows per site (robots, open jobs, low shelves, last
//! contact), and what a store manager sees first.

use serde::{Deserialize, Serialize};

use crate::ids::StoreId;
use crate::validate::{Validate, ValidationError};
use crate::TimestampMs;

/// Most stores one summary lists.
pub const MAX_SITES: usize = 10_000;

/// One store's summary.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SiteSummary {
    pub store: StoreId,
    /// Robots known in the store, and of them those online now.
    pub robots: u32,
    pub robots_online: u32,
    /// Jobs queued, assigned or running.
    pub open_jobs: u32,
    /// Shelves below the store's restock threshold with no job open.
    pub low_shelves: u32,
    /// When a robot of the store was last heard from (its newest state),
    /// if ever.
    pub last_contact_ms: Option<TimestampMs>,
}

impl Validate for SiteSummary {
    fn validate(&self) -> Result<(), ValidationError> {
        self.store.validate()
    }
}

/// Most peers and conflicts a chain status lists.
pub const MAX_CHAIN_LIST: usize = 10_000;

/// What one site knows of the chain: its library, the conflicts in it (for
/// an admin to settle), and every other site heard from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChainStatus {
    /// This site's name in the chain.
    pub site: StoreId,
    /// Whether this coordinator is linked into a chain at all.
    pub linked: bool,
    /// Versions held, siblings counted, and the library's fingerprint
    /// (hex SHA-256; equal at two sites, equal libraries).
    pub library_versions: u32,
    pub fingerprint: String,
    /// Versions taken from other sites, and siblings kept.
    pub adopted: u32,
    pub siblings: u32,
    pub conflicts: Vec<ChainConflict>,
    pub peers: Vec<ChainPeer>,
    /// Hypotheses of the prior's counts summed over the chain's sites.
    pub prior_programs: u32,
}

/// Two or more sites made different content under one program version
/// (each while cut off from the other): both are kept, each with its
/// origin. Each site runs the one it stored first (its own, if it made
/// one) until an admin settles it with a new version.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChainConflict {
    pub program: crate::ProgramId,
    pub version: u32,
    /// The sites that made each sibling.
    pub origins: Vec<StoreId>,
    /// The site whose sibling runs here.
    pub running: StoreId,
}

/// Another site, as last heard.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChainPeer {
    pub site: StoreId,
    pub heard_ms: TimestampMs,
    pub library_versions: u32,
    /// Whether its library's fingerprint equals this site's.
    pub in_step: bool,
    /// The stores it serves, at a glance.
    pub summaries: Vec<SiteSummary>,
}

impl Validate for ChainStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        self.site.validate()?;
        for (field, len) in [("conflicts", self.conflicts.len()), ("peers", self.peers.len())] {
            if len > MAX_CHAIN_LIST {
                return Err(ValidationError::Invalid { field, reason: format!("{len} entries, at most {MAX_CHAIN_LIST}") });
            }
        }
        self.peers.iter().try_for_each(|p| p.summaries.iter().try_for_each(Validate::validate))
    }
}
