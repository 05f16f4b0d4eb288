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
