//! The chain link: a Zenoh router of the site's own, apart from the
//! robots' link, that listens for the chain's other routers (headquarters)
//! or links to them over the WAN (a store), and retries a lost link for as
//! long as it runs. Only the `shelf/chain/...` keys travel on it: jobs,
//! robots and shelves stay on the store's own link.
//!
//! What it carries (see `protocol::messages::site_to_site`): each site
//! announces its library's fingerprint every `chain.announce_ms` and
//! publishes each version it stores at once; a site that hears a
//! fingerprint unlike its own asks that site for its index, then for what
//! it lacks, a page at a time, in a task beside the loop. Whatever comes
//! back goes through the loop's [`crate::fleet::Fleet`], which checks it.

use std::collections::BTreeMap;
use std::time::Duration;

use protocol::keys::{ChainChannel, ChainKey};
use protocol::messages::site_to_site::{LibraryFingerprint, SiteCounts, SiteMessage, SiteQuery, SiteReply, VersionDigest, MAX_VERSIONS_PER_QUERY};
use protocol::{now_ms, wire, ShelfProgram, StoreId};
use tokio::sync::mpsc;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;

use super::event_loop::Server;
use crate::config::ChainConfig;
use crate::error::CoordinatorError;
use crate::security::Security;

/// What the chain link brings the loop.
pub(super) enum ChainEvent {
    /// Another site's announcement or new version.
    Message(Sample),
    /// Another site asks this one.
    Query(Query),
    /// A fetch beside the loop got an answer, or ended.
    Fetched(Fetched),
    /// Time to announce.
    AnnounceDue,
}

/// What a fetch task sends back.
pub(super) enum Fetched {
    Index {
        from: StoreId,
        index: Vec<VersionDigest>,
    },
    Versions {
        from: StoreId,
        programs: Vec<ShelfProgram>,
    },
    Prior {
        from: StoreId,
        counts: SiteCounts,
    },
    /// The fetch of `from`'s library ended: every page in (`complete`), or
    /// a failure (the next announcement tries again).
    Done {
        from: StoreId,
        complete: bool,
    },
}

/// The chain router session and what is declared on it.
pub(super) struct ChainLink {
    session: zenoh::Session,
    site: StoreId,
    /// Whether this site is a hub (it listens: headquarters).
    hub: bool,
    /// The hubs' announcements.
    messages: Subscriber<FifoChannelHandler<Sample>>,
    /// A hub's: the stores' announcements.
    stores: Option<Subscriber<FifoChannelHandler<Sample>>>,
    versions: Subscriber<FifoChannelHandler<Sample>>,
    library: Queryable<FifoChannelHandler<Query>>,
    fetched_tx: mpsc::Sender<Fetched>,
    fetched_rx: mpsc::Receiver<Fetched>,
    /// Sites whose library is being fetched (one fetch per site at a
    /// time), with the fingerprint they announced.
    fetching: BTreeMap<StoreId, LibraryFingerprint>,
    announce: tokio::time::Interval,
    query_timeout: Duration,
}

impl ChainLink {
    /// Opens the chain router for `site` on `config`'s endpoints: listening
    /// on `tls/` with the sites' access control from `security`, linking
    /// out with the site's credential.
    pub async fn open(config: &ChainConfig, site: StoreId, lease_ms: u64, security: &Security) -> Result<Self, CoordinatorError> {
        let parts = if config.listen.iter().any(|e| e.starts_with("tls/")) { security.chain_router_security(now_ms())? } else { None };
        let router = parts.as_ref().map(|p| p.borrow());
        let credentials = match &config.credentials {
            Some(dir) => Some(fleet_link::Credentials::load(dir).map_err(|e| CoordinatorError::Config(format!("chain.credentials: {}: {e}", dir.display())))?),
            None => None,
        };
        let zenoh_config = fleet_link::chain_router_config(&config.listen, &config.connect, lease_ms, router.as_ref(), credentials.as_ref())?;
        let session = zenoh::open(zenoh_config).await?;
        let mut announce = tokio::time::interval(Duration::from_millis(config.announce_ms));
        announce.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let (fetched_tx, fetched_rx) = mpsc::channel(64);
        // A hub (a site others link to) hears every site's announcement; a
        // store hears the hubs'.
        let hub = config.is_hub();
        let stores = if hub { Some(session.declare_subscriber(ChainChannel::Announce.all_sites()).await?) } else { None };
        Ok(ChainLink {
            hub,
            stores,
            messages: session.declare_subscriber(ChainChannel::Hub.all_sites()).await?,
            versions: session.declare_subscriber(ChainChannel::Version.all_sites()).await?,
            library: session.declare_queryable(ChainKey::new(&site, ChainChannel::Library).to_string()).await?,
            session,
            site,
            fetched_tx,
            fetched_rx,
            fetching: BTreeMap::new(),
            announce,
            query_timeout: Duration::from_millis(config.query_timeout_ms),
        })
    }

    /// The next thing the link brings (pending for ever once its session
    /// is closed: the chain is not what the coordinator lives on).
    pub async fn next(&mut self) -> ChainEvent {
        let stores = async {
            match &self.stores {
                Some(stores) => stores.recv_async().await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            Ok(s) = self.messages.recv_async() => ChainEvent::Message(s),
            Ok(s) = stores => ChainEvent::Message(s),
            Ok(s) = self.versions.recv_async() => ChainEvent::Message(s),
            Ok(q) = self.library.recv_async() => ChainEvent::Query(q),
            Some(f) = self.fetched_rx.recv() => ChainEvent::Fetched(f),
            _ = self.announce.tick() => ChainEvent::AnnounceDue,
        }
    }

    /// Publishes `message` on this site's `channel` key, beside the loop.
    fn publish(&self, channel: ChainChannel, message: &SiteMessage) {
        let (session, key, payload) = (self.session.clone(), ChainKey::new(&self.site, channel).to_string(), wire::encode(message));
        tokio::spawn(async move {
            if let Err(e) = session.put(key, payload).await {
                tracing::debug!(error = %e, "chain publication not sent");
            }
        });
    }

    /// Asks `from` for its index, then every page of what `missing` says
    /// this site lacks; runs beside the loop.
    fn fetch_index(&mut self, from: StoreId, announced: LibraryFingerprint) {
        if self.fetching.contains_key(&from) {
            return;
        }
        self.fetching.insert(from.clone(), announced);
        let (session, tx, timeout) = (self.session.clone(), self.fetched_tx.clone(), self.query_timeout);
        tokio::spawn(async move {
            let key = ChainKey::new(&from, ChainChannel::Library).to_string();
            match fleet_link::query::<SiteReply>(&session, &key, wire::encode(&SiteQuery::Index), timeout).await {
                Ok(SiteReply::Index(index)) => {
                    let _ = tx.send(Fetched::Index { from, index }).await;
                }
                other => {
                    tracing::debug!(site = %from, answer = ?other.map(|_| "not an index"), "chain index not fetched");
                    let _ = tx.send(Fetched::Done { from, complete: false }).await;
                }
            }
        });
    }

    /// Fetches `missing` from `from`, a page at a time, then says done.
    fn fetch_versions(&self, from: StoreId, missing: Vec<VersionDigest>) {
        let (session, tx, timeout) = (self.session.clone(), self.fetched_tx.clone(), self.query_timeout);
        tokio::spawn(async move {
            let key = ChainKey::new(&from, ChainChannel::Library).to_string();
            let mut complete = true;
            for page in missing.chunks(MAX_VERSIONS_PER_QUERY) {
                let query = wire::encode(&SiteQuery::Versions(page.to_vec()));
                match fleet_link::query::<SiteReply>(&session, &key, query, timeout).await {
                    Ok(SiteReply::Versions(programs)) => {
                        if tx.send(Fetched::Versions { from: from.clone(), programs }).await.is_err() {
                            return;
                        }
                    }
                    other => {
                        tracing::debug!(site = %from, answer = ?other.map(|_| "not versions"), "chain versions not fetched");
                        complete = false;
                        break;
                    }
                }
            }
            let _ = tx.send(Fetched::Done { from, complete }).await;
        });
    }

    /// Asks `from` for its prior counts, beside the loop.
    fn fetch_prior(&self, from: StoreId) {
        let (session, tx, timeout) = (self.session.clone(), self.fetched_tx.clone(), self.query_timeout);
        tokio::spawn(async move {
            let key = ChainKey::new(&from, ChainChannel::Library).to_string();
            if let Ok(SiteReply::Prior(counts)) = fleet_link::query::<SiteReply>(&session, &key, wire::encode(&SiteQuery::Prior), timeout).await {
                let _ = tx.send(Fetched::Prior { from, counts }).await;
            }
        });
    }

    pub async fn close(self) {
        let session = self.session.clone();
        drop(self);
        let _ = session.close().await;
    }
}

impl Server {
    /// One event of the chain link.
    pub(super) fn on_chain(&mut self, event: ChainEvent) {
        let Some(chain) = self.chain.as_mut() else { return };
        match event {
            ChainEvent::AnnounceDue => {
                let channel = if chain.hub { ChainChannel::Hub } else { ChainChannel::Announce };
                chain.publish(channel, &SiteMessage::Announce(self.fleet.chain_announce(now_ms())));
            }
            ChainEvent::Message(sample) => {
                let key_text = sample.key_expr().as_str().to_string();
                let key = match ChainKey::parse(&key_text) {
                    Ok(key) if key.site != chain.site => key,
                    Ok(_) => return, // this site's own, routed back
                    Err(e) => return self.metrics.refuse(&self.metrics.chain_rejected, &key_text, "malformed chain key", &e),
                };
                match wire::decode_valid::<SiteMessage>(&sample.payload().to_bytes()) {
                    Ok(SiteMessage::Announce(announce)) if announce.site == key.site && matches!(key.channel, ChainChannel::Announce | ChainChannel::Hub) => {
                        let announced = announce.library;
                        let wants = self.fleet.chain_heard(announce, now_ms());
                        if wants.index {
                            chain.fetch_index(key.site.clone(), announced);
                        }
                        if wants.prior {
                            chain.fetch_prior(key.site);
                        }
                    }
                    Ok(SiteMessage::Version(program)) if key.channel == ChainChannel::Version => {
                        self.fleet.chain_receive(vec![program], &key.site);
                    }
                    Ok(_) => self.metrics.refuse(&self.metrics.chain_rejected, &key_text, "a chain message on the wrong key or in another site's name", &""),
                    Err(e) => self.metrics.refuse(&self.metrics.chain_rejected, &key_text, "malformed chain message", &e),
                }
            }
            ChainEvent::Query(query) => {
                let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                let reply = match wire::decode_valid::<SiteQuery>(&bytes) {
                    Ok(q) => self.fleet.chain_answer(&q),
                    Err(e) => {
                        self.metrics.refuse(&self.metrics.chain_rejected, query.key_expr().as_str(), "malformed chain query", &e);
                        SiteReply::Refused(e.to_string())
                    }
                };
                tokio::spawn(async move {
                    if let Err(e) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
                        tracing::debug!(error = %e, "chain answer not sent");
                    }
                });
            }
            ChainEvent::Fetched(Fetched::Index { from, index }) => {
                let missing = self.fleet.chain_missing(&index);
                if missing.is_empty() {
                    if let Some(announced) = chain.fetching.remove(&from) {
                        self.fleet.chain_synced(&from, announced);
                    }
                } else {
                    chain.fetch_versions(from, missing);
                }
            }
            ChainEvent::Fetched(Fetched::Versions { from, programs }) => {
                let merge = self.fleet.chain_receive(programs, &from);
                if merge.adopted + merge.siblings > 0 {
                    tracing::info!(site = %from, adopted = merge.adopted, siblings = merge.siblings, deferred = merge.deferred, "library merged");
                }
            }
            ChainEvent::Fetched(Fetched::Prior { from, counts }) => self.fleet.chain_counts(counts, &from),
            ChainEvent::Fetched(Fetched::Done { from, complete }) => {
                if let (Some(announced), true) = (chain.fetching.remove(&from), complete) {
                    self.fleet.chain_synced(&from, announced);
                }
            }
        }
    }

    /// Reopens the chain router with the sites' access control valid now
    /// (a site was enrolled or revoked); the stores link again on their
    /// own within Zenoh's retry period.
    pub(super) async fn reopen_chain(&mut self) -> Result<(), CoordinatorError> {
        let (Some(old), Some(config)) = (self.chain.take(), self.config.chain.clone()) else { return Ok(()) };
        old.close().await;
        self.chain = Some(ChainLink::open(&config, self.config.chain_site(), self.config.lease_ms, &self.security).await?);
        tracing::info!("chain router reopened with the new access control");
        Ok(())
    }

    /// Publishes the versions stored here since the last event.
    pub(super) fn publish_chain_versions(&mut self) {
        let Some(chain) = self.chain.as_ref() else { return };
        for program in self.fleet.take_chain_publications() {
            chain.publish(ChainChannel::Version, &SiteMessage::Version(program));
        }
    }
}
