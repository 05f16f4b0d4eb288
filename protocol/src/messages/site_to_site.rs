//! Sent by one site of a chain (a store's coordinator, headquarters) to
//! the others, on the chain's keys ([`crate::keys::ChainKey`]): what each
//! site publishes, and what it asks and answers of another.
//!
//! Replication is anti-entropy: each site announces a fingerprint of its
//! library and the revision of its prior counts; a site that hears a
//! fingerprint unlike its own asks that site for its index, then for the
//! versions it lacks. A version just stored is also published at once, so
//! a program taught at one site is usable at the others within a round
//! trip while the link is up.

use serde::{Deserialize, Serialize};

use crate::ids::{ProgramId, StoreId};
use crate::program::ShelfProgram;
use crate::site::SiteSummary;
use crate::validate::{Validate, ValidationError};
use crate::TimestampMs;

/// Most entries of a library index.
pub const MAX_INDEX_ENTRIES: usize = 100_000;
/// Most versions asked for, or sent, in one query.
pub const MAX_VERSIONS_PER_QUERY: usize = 64;
/// Most hypotheses a site's counts cover.
pub const MAX_COUNTS: usize = 10_000;
/// Most stores one announcement summarises.
pub const MAX_SUMMARIES: usize = 64;

/// Published on the site's `announce` and `version` keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SiteMessage {
    Announce(SiteAnnounce),
    /// A version the site has just stored (taught, uploaded or imported).
    Version(ShelfProgram),
}

/// A site's periodic word to the chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiteAnnounce {
    pub site: StoreId,
    pub sent_ms: TimestampMs,
    pub library: LibraryFingerprint,
    /// The revision of the site's own prior counts (asked for when newer).
    pub prior_revision: u64,
    /// The stores the site serves, at a glance (none for headquarters).
    pub summaries: Vec<SiteSummary>,
}

/// What a library holds, in 36 bytes: equal fingerprints, equal libraries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct LibraryFingerprint {
    /// Versions held, siblings counted.
    pub versions: u32,
    /// SHA-256 over the digests of every version held, in order.
    pub digest: [u8; 32],
}

/// One version of the index: its program, number and content digest.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct VersionDigest {
    pub program: ProgramId,
    pub version: u32,
    /// SHA-256 of the version's wire encoding.
    pub digest: [u8; 32],
}

/// A query on another site's `library` key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SiteQuery {
    /// Every version it holds, as digests.
    Index,
    /// These versions, whole.
    Versions(Vec<VersionDigest>),
    /// Its own prior counts.
    Prior,
}

/// A site's answer to a [`SiteQuery`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SiteReply {
    Index(Vec<VersionDigest>),
    Versions(Vec<ShelfProgram>),
    Prior(SiteCounts),
    Refused(String),
}

/// One site's Dirichlet counts over the fleet's hypothesis space (the
/// goals of the programs confirmed there), sent whole with a revision
/// that grows with each change, never as increments: a repeat replaces,
/// so no site is ever counted twice.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SiteCounts {
    pub site: StoreId,
    pub revision: u64,
    pub counts: Vec<u32>,
}

fn at_most(field: &'static str, len: usize, max: usize) -> Result<(), ValidationError> {
    if len > max {
        return Err(ValidationError::Invalid { field, reason: format!("{len} entries, at most {max}") });
    }
    Ok(())
}

impl Validate for VersionDigest {
    fn validate(&self) -> Result<(), ValidationError> {
        self.program.validate()?;
        if self.version == 0 {
            return Err(ValidationError::Invalid { field: "version", reason: "versions start at 1".into() });
        }
        Ok(())
    }
}

impl Validate for SiteCounts {
    fn validate(&self) -> Result<(), ValidationError> {
        self.site.validate()?;
        at_most("counts", self.counts.len(), MAX_COUNTS)
    }
}

impl Validate for SiteAnnounce {
    fn validate(&self) -> Result<(), ValidationError> {
        self.site.validate()?;
        at_most("summaries", self.summaries.len(), MAX_SUMMARIES)?;
        self.summaries.iter().try_for_each(Validate::validate)
    }
}

impl Validate for SiteMessage {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            SiteMessage::Announce(announce) => announce.validate(),
            SiteMessage::Version(program) => program.validate(),
        }
    }
}

impl Validate for SiteQuery {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            SiteQuery::Index | SiteQuery::Prior => Ok(()),
            SiteQuery::Versions(wanted) => {
                at_most("versions", wanted.len(), MAX_VERSIONS_PER_QUERY)?;
                wanted.iter().try_for_each(Validate::validate)
            }
        }
    }
}

impl Validate for SiteReply {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            SiteReply::Index(index) => {
                at_most("index", index.len(), MAX_INDEX_ENTRIES)?;
                index.iter().try_for_each(Validate::validate)
            }
            SiteReply::Versions(programs) => {
                at_most("versions", programs.len(), MAX_VERSIONS_PER_QUERY)?;
                programs.iter().try_for_each(Validate::validate)
            }
            SiteReply::Prior(counts) => counts.validate(),
            SiteReply::Refused(_) => Ok(()),
        }
    }
}
