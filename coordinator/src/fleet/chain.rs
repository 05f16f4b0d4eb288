//! The fleet's side of the chain ([`crate::chain`]): the library as the
//! chain sees it (every version held here, siblings included), this site's
//! own prior counts beside every other site's, and what the other sites
//! last said of themselves. The server's chain link carries the messages;
//! everything here is synchronous and tested without a network.
//!
//! A version from another site is *adopted* (stored and usable here) when
//! it is the next of its program here; a different content under a version
//! held is kept as a *sibling* and named as a conflict; a version whose
//! predecessor has not arrived yet is *deferred* (the next index pass
//! brings both, in order).

use std::collections::{BTreeMap, BTreeSet};

use protocol::messages::coordinator_to_client::Reply;
use protocol::messages::site_to_site::{LibraryFingerprint, SiteAnnounce, SiteCounts, SiteQuery, SiteReply, VersionDigest, MAX_VERSIONS_PER_QUERY};
use protocol::{ChainConflict, ChainPeer, ChainStatus, ProgramRef, ShelfProgram, SiteSummary, StoreId, TimestampMs, Validate};
use skill_store::StorageError;

use super::{Fleet, Metrics};
use crate::chain::{ChainLibrary, ChainPrior};

/// Most other sites one site keeps (a bound on memory under a flood of
/// made-up site names on an unsecured chain router).
const MAX_PEERS: usize = protocol::MAX_CHAIN_LIST;

/// Most contents kept under one program version (the one held and its
/// siblings): past it another site's sibling is refused and counted.
const MAX_SIBLINGS: usize = 8;

/// A site not heard for this long is asked for its index at its first
/// word (its link has just come back), without waiting for a second.
const HEARD_AGAIN_AFTER_MS: u64 = 5_000;

/// What this site knows of the chain.
#[derive(Debug)]
pub struct ChainState {
    /// This site's name in the chain.
    pub(super) site: StoreId,
    /// Whether a chain link runs (set by the server).
    linked: bool,
    library: ChainLibrary,
    /// Every site's newest counts, this site's own included.
    prior: ChainPrior,
    /// Versions stored here that came from other sites.
    adopted: BTreeSet<ProgramRef>,
    peers: BTreeMap<StoreId, PeerView>,
    /// Versions stored here since the link last took them, to publish.
    to_publish: Vec<ShelfProgram>,
}

/// Another site, as last heard.
#[derive(Debug, Clone)]
struct PeerView {
    heard_ms: TimestampMs,
    library: LibraryFingerprint,
    /// Its library as of the last complete fetch from it: heard again
    /// unchanged, there is nothing to fetch (it may lack what this site
    /// has; it fetches that itself).
    synced: Option<LibraryFingerprint>,
    summaries: Vec<SiteSummary>,
}

/// What a site's announcement calls for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChainWants {
    /// Its library differs from this one's: ask for its index.
    pub index: bool,
    /// Its counts are newer than those held: ask for them.
    pub prior: bool,
}

/// What one batch of versions from another site did here.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChainMerge {
    pub adopted: u32,
    pub known: u32,
    pub siblings: u32,
    /// Its predecessor is not here yet.
    pub deferred: u32,
    /// Invalid, or past the library's bounds (counted, logged).
    pub refused: u32,
}

impl ChainState {
    pub(super) fn new(site: StoreId) -> Self {
        ChainState {
            site,
            linked: false,
            library: ChainLibrary::default(),
            prior: ChainPrior::default(),
            adopted: BTreeSet::new(),
            peers: BTreeMap::new(),
            to_publish: Vec::new(),
        }
    }

    /// Whether `program` (a version held here) came from another site.
    pub(super) fn is_adopted(&self, program: &ProgramRef) -> bool {
        self.adopted.contains(program)
    }
}

impl Fleet {
    /// Reads the chain's records: every version held, the siblings, what
    /// was adopted, each site's counts.
    pub(super) fn load_chain(&mut self) -> Result<(), StorageError> {
        for latest in self.storage.latest_programs()? {
            for version in self.storage.program_versions(&latest.id)? {
                self.chain.library.insert(version);
            }
        }
        for sibling in self.storage.siblings()? {
            self.chain.library.insert(sibling);
        }
        self.chain.adopted = self.storage.adopted_programs()?.into_iter().collect();
        for counts in self.storage.site_counts()? {
            self.chain.prior.merge(counts);
        }
        Ok(())
    }

    /// Says the server runs a chain link (the status shows it).
    pub fn set_chain_linked(&mut self) {
        self.chain.linked = true;
    }

    /// This site's name in the chain.
    pub fn chain_site(&self) -> &StoreId {
        &self.chain.site
    }

    /// Notes a version just stored here (taught, uploaded, imported).
    pub(super) fn note_stored(&mut self, program: &ShelfProgram) {
        self.chain.library.insert(program.clone());
        if self.chain.linked {
            self.chain.to_publish.push(program.clone());
        }
    }

    /// Versions stored here since the last call, for the link to publish.
    pub fn take_chain_publications(&mut self) -> Vec<ShelfProgram> {
        std::mem::take(&mut self.chain.to_publish)
    }

    /// This site's periodic word to the chain.
    pub fn chain_announce(&self, now: TimestampMs) -> SiteAnnounce {
        let own = self.chain.prior.sites().find(|s| s.site == self.chain.site);
        let mut summaries = if self.rules.site.is_some() { self.site_summaries() } else { Vec::new() };
        summaries.truncate(protocol::messages::site_to_site::MAX_SUMMARIES);
        SiteAnnounce {
            site: self.chain.site.clone(),
            sent_ms: now,
            library: self.chain.library.fingerprint(),
            prior_revision: own.map_or(0, |c| c.revision),
            summaries,
        }
    }

    /// Answers another site's query on this site's library key.
    pub fn chain_answer(&self, query: &SiteQuery) -> SiteReply {
        match query {
            SiteQuery::Index => SiteReply::Index(self.chain.library.index()),
            SiteQuery::Versions(wanted) => {
                SiteReply::Versions(wanted.iter().take(MAX_VERSIONS_PER_QUERY).filter_map(|e| self.chain.library.get(e).cloned()).collect())
            }
            SiteQuery::Prior => match self.chain.prior.sites().find(|s| s.site == self.chain.site) {
                Some(own) => SiteReply::Prior(own.clone()),
                None => SiteReply::Prior(SiteCounts { site: self.chain.site.clone(), revision: 0, counts: vec![0; self.space.len()] }),
            },
        }
    }

    /// Notes another site's announcement; what to ask it for.
    pub fn chain_heard(&mut self, announce: SiteAnnounce, now: TimestampMs) -> ChainWants {
        if announce.site == self.chain.site {
            return ChainWants::default();
        }
        if self.chain.peers.len() >= MAX_PEERS && !self.chain.peers.contains_key(&announce.site) {
            self.metrics.refuse(&self.metrics.chain_rejected, announce.site.as_str(), "more sites than the chain keeps", &MAX_PEERS);
            return ChainWants::default();
        }
        let held_revision = self.chain.prior.sites().find(|s| s.site == announce.site).map_or(0, |c| c.revision);
        let held = self.chain.peers.get(&announce.site);
        let synced = held.and_then(|p| p.synced);
        // A library that differs in two announcements in a row: a version
        // just published is usually on its way already (it travels on its
        // own), so the index is asked for only if the difference stays.
        // A site heard for the first time, or again after a gap (a link
        // back up), is asked at once.
        let steady = held.is_none_or(|p| p.library == announce.library || now.saturating_sub(p.heard_ms) > HEARD_AGAIN_AFTER_MS);
        let wants = ChainWants {
            index: announce.library != self.chain.library.fingerprint() && synced != Some(announce.library) && steady,
            prior: announce.prior_revision > held_revision,
        };
        let peer = PeerView { heard_ms: now, library: announce.library, synced, summaries: announce.summaries };
        self.chain.peers.insert(announce.site, peer);
        wants
    }

    /// Notes that everything `from` held when it announced `announced`
    /// was fetched (and merged or refused here).
    pub fn chain_synced(&mut self, from: &StoreId, announced: LibraryFingerprint) {
        if let Some(peer) = self.chain.peers.get_mut(from) {
            peer.synced = Some(announced);
        }
    }

    /// The entries of another site's index this site lacks, in program
    /// and version order (a program's versions arrive in sequence).
    pub fn chain_missing(&self, index: &[VersionDigest]) -> Vec<VersionDigest> {
        let mut missing: Vec<VersionDigest> = index.iter().filter(|e| !self.chain.library.holds(e)).cloned().collect();
        missing.sort();
        missing
    }

    /// Takes versions another site sent (an answer, or one it published).
    pub fn chain_receive(&mut self, mut programs: Vec<ShelfProgram>, from: &StoreId) -> ChainMerge {
        programs.sort_by(|a, b| (&a.id, a.version).cmp(&(&b.id, b.version)));
        let mut merge = ChainMerge::default();
        let mut stored_any = false;
        for program in programs {
            if let Err(e) = program.validate() {
                self.metrics.refuse(&self.metrics.chain_rejected, from.as_str(), "invalid program version from another site", &e);
                merge.refused += 1;
                continue;
            }
            let sibling = crate::chain::Sibling::new(program.clone());
            let entry = VersionDigest { program: program.id.clone(), version: program.version, digest: sibling.digest };
            if self.chain.library.holds(&entry) {
                merge.known += 1;
                continue;
            }
            if self.chain.library.contents(&program.id, program.version) >= MAX_SIBLINGS {
                self.metrics.refuse(&self.metrics.chain_rejected, from.as_str(), "too many siblings of one version", &program.reference());
                merge.refused += 1;
                continue;
            }
            if self.chain.library.has_version(&program.id, program.version) {
                // Another site made this version too, with other content.
                match self.storage.put_sibling(&program, &sibling.digest) {
                    Ok(()) => {
                        tracing::warn!(program = %program.reference(), origin = %program.provenance.store, from = %from, "a sibling version: kept beside the one held");
                        self.chain.library.insert(program);
                        Metrics::bump(&self.metrics.chain_siblings);
                        merge.siblings += 1;
                        self.changes.programs = true;
                    }
                    Err(e) => {
                        tracing::error!(error = %e, "a sibling version was not kept");
                        merge.refused += 1;
                    }
                }
                continue;
            }
            let next = match self.storage.latest_program(&program.id) {
                Ok(latest) => latest.map_or(1, |l| l.version + 1),
                Err(e) => {
                    tracing::error!(error = %e, "cannot read the library");
                    merge.refused += 1;
                    continue;
                }
            };
            if program.version != next {
                merge.deferred += 1;
                continue;
            }
            if let Some(Reply::Error { message, .. }) = self.library_refusal([&program]) {
                self.metrics.refuse(&self.metrics.chain_rejected, from.as_str(), "a version from another site is past this library's bounds", &message);
                merge.refused += 1;
                continue;
            }
            match self.storage.adopt_program(&program) {
                Ok(()) => {
                    tracing::info!(program = %program.reference(), origin = %program.provenance.store, from = %from, "program adopted from the chain");
                    self.chain.adopted.insert(program.reference());
                    self.chain.library.insert(program);
                    Metrics::bump(&self.metrics.chain_adopted);
                    merge.adopted += 1;
                    stored_any = true;
                }
                Err(e) => {
                    tracing::error!(error = %e, "an adopted version was not stored");
                    merge.refused += 1;
                }
            }
        }
        if stored_any {
            if let Err(e) = self.relearn_prior() {
                tracing::error!(error = %e, "cannot relearn the prior");
            }
        }
        merge
    }

    /// Takes another site's counts, if newer than those held.
    pub fn chain_counts(&mut self, counts: SiteCounts, from: &StoreId) {
        if let Err(e) = counts.validate() {
            self.metrics.refuse(&self.metrics.chain_rejected, from.as_str(), "invalid prior counts from another site", &e);
            return;
        }
        if counts.site == self.chain.site || counts.site != *from {
            self.metrics.refuse(&self.metrics.chain_rejected, from.as_str(), "prior counts in another site's name", &counts.site);
            return;
        }
        if self.chain.prior.merge(counts.clone()) {
            if let Err(e) = self.storage.put_site_counts(&counts) {
                tracing::error!(error = %e, "a site's counts were not kept");
            }
            if let Err(e) = self.relearn_prior() {
                tracing::error!(error = %e, "cannot relearn the prior");
            }
        }
    }

    /// Replaces this site's own counts when they changed (from
    /// `relearn_prior`), with the next revision, kept in the store so
    /// that a restart never sends an older revision.
    pub(super) fn set_own_counts(&mut self, counts: Vec<u32>) {
        let held = self.chain.prior.sites().find(|s| s.site == self.chain.site).cloned();
        if held.as_ref().is_some_and(|h| h.counts == counts) {
            return;
        }
        let own = SiteCounts { site: self.chain.site.clone(), revision: held.map_or(1, |h| h.revision + 1), counts };
        if let Err(e) = self.storage.put_site_counts(&own) {
            tracing::error!(error = %e, "this site's counts were not kept");
        }
        self.chain.prior.merge(own);
    }

    /// Every site's newest counts summed, this site's own included.
    pub(super) fn chain_counts_total(&self) -> Vec<u32> {
        self.chain.prior.total(self.space.len())
    }

    /// The summaries other sites gave of the stores they serve.
    pub(super) fn peer_summaries(&self) -> impl Iterator<Item = &SiteSummary> {
        self.chain.peers.values().flat_map(|p| p.summaries.iter())
    }

    /// What this site knows of the chain.
    pub fn chain_status(&self) -> ChainStatus {
        let own = self.chain.library.fingerprint();
        let found = self.chain.library.conflicts();
        let siblings = found.iter().map(|c| c.origins.len() as u32 - 1).sum();
        let conflicts = found
            .into_iter()
            .map(|c| {
                let running = self.running_sibling(&c.program, c.version).unwrap_or_else(|| c.origins[0].clone());
                ChainConflict { program: c.program, version: c.version, origins: c.origins, running }
            })
            .collect();
        ChainStatus {
            site: self.chain.site.clone(),
            linked: self.chain.linked,
            library_versions: own.versions,
            fingerprint: own.digest.iter().map(|b| format!("{b:02x}")).collect(),
            adopted: self.chain.adopted.len() as u32,
            siblings,
            conflicts,
            peers: self
                .chain
                .peers
                .iter()
                .map(|(site, p)| ChainPeer {
                    site: site.clone(),
                    heard_ms: p.heard_ms,
                    library_versions: p.library.versions,
                    in_step: p.library == own,
                    summaries: p.summaries.clone(),
                })
                .collect(),
            prior_programs: self.prior.programs_learned,
        }
    }

    /// The origin of the content stored (and run) under a version.
    fn running_sibling(&self, program: &protocol::ProgramId, version: u32) -> Option<StoreId> {
        self.storage.program(program, version).ok().flatten().map(|p| p.provenance.store)
    }
}
