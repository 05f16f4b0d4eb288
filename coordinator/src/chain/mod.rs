//! The chain: what sites (store coordinators, headquarters) share, and how
//! what each one holds merges with what the others send.
//!
//! Sites share the program library and the prior; jobs, robots and shelves
//! stay at their site. A site can be cut off from the others for hours
//! (a WAN outage) and keeps working; when it comes back, each side sends
//! what it holds and merges what it gets. The merges here are what make
//! that safe: they are unions and per-site maxima, so they give the same
//! result whatever the order, however often a message is repeated and
//! however the sites were partitioned (proptest checks it).
//!
//! - [`library`]: program versions, immutable, merged by union; two sites
//!   that made the same version of one program during an outage keep both,
//!   as siblings with their provenance, and the conflict is named.
//! - [`prior`]: each site's Dirichlet counts (its own confirmed programs),
//!   merged by keeping each site's newest counts and summed over sites, so
//!   a reconnect never counts a site twice.

pub mod library;
pub mod prior;

pub use library::{ChainLibrary, Conflict, Merged, Sibling};
pub use prior::{ChainPrior, SiteCounts};
