//! What a site of a chain keeps of the other sites' work beside its own
//! library: the versions it adopted from them (usable here, but not this
//! site's own teaching, so not in its prior counts), the siblings (another
//! site's different content under a version this site already holds), and
//! each site's newest prior counts.

use protocol::messages::site_to_site::SiteCounts;
use protocol::{ProgramRef, ShelfProgram};

use crate::Result;

/// Persistence of the chain's records.
pub trait ChainStorage: Send + Sync + 'static {
    /// Stores a version another site made, as [`crate::Storage::put_program`]
    /// does (the next of its program), marked as adopted.
    fn adopt_program(&self, program: &ShelfProgram) -> Result<()>;
    /// The versions adopted from other sites.
    fn adopted_programs(&self) -> Result<Vec<ProgramRef>>;

    /// Keeps a sibling: another content under a version held (idempotent
    /// per content digest).
    fn put_sibling(&self, program: &ShelfProgram, digest: &[u8; 32]) -> Result<()>;
    /// Every sibling kept, by program and version.
    fn siblings(&self) -> Result<Vec<ShelfProgram>>;

    /// Replaces a site's prior counts.
    fn put_site_counts(&self, counts: &SiteCounts) -> Result<()>;
    /// The newest counts of every site heard from.
    fn site_counts(&self) -> Result<Vec<SiteCounts>>;
}
