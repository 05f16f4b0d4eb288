//! Sites: a store's own coordinator (`serve --site STORE`) serves that
//! store alone, so whatever names another store is refused with the
//! reason, and a robot of another store is not admitted; and each store
//! served, at a glance (what a chain's headquarters shows per site).

use std::collections::BTreeMap;

use protocol::messages::client_to_coordinator::Request;
use protocol::{JobStateKind, Member, SiteSummary, StoreId, Urgency};

use super::Fleet;

impl Fleet {
    /// Why `request` is not this site's to serve (it names another store),
    /// or `None`. Reads are answered: they find nothing of other stores.
    pub fn outside_site(&self, request: &Request) -> Option<String> {
        let site = self.rules.site.as_ref()?;
        let store = match request {
            Request::SubmitJob(spec) => &spec.store,
            Request::PutLayout(layout) => &layout.store,
            Request::Scan(query) => query.store.as_ref()?,
            Request::Enroll { member: Member::Robot { store, .. }, .. } => store,
            _ => return None,
        };
        (store != site).then(|| not_this_site(site, store))
    }

    /// Each store served, at a glance: every store with a layout, a robot
    /// or an open job (the site's one store on a store's coordinator).
    pub fn site_summaries(&self) -> Vec<SiteSummary> {
        let mut sites: BTreeMap<StoreId, SiteSummary> = BTreeMap::new();
        for store in self.layouts.keys() {
            summary(&mut sites, store);
        }
        for entry in self.robots.values() {
            let s = summary(&mut sites, &entry.state.store);
            s.robots += 1;
            s.robots_online += u32::from(entry.online);
            if entry.state.at_ms > 0 {
                s.last_contact_ms = s.last_contact_ms.max(Some(entry.state.at_ms));
            }
        }
        for kind in [JobStateKind::Queued, JobStateKind::Assigned, JobStateKind::Running] {
            for id in self.index.ids(kind) {
                if let Some(record) = self.jobs.get(id) {
                    summary(&mut sites, &record.job.store).open_jobs += 1;
                }
            }
        }
        for shelf in self.shelves.values().filter(|s| self.attention(s).urgency == Urgency::Restock) {
            summary(&mut sites, &shelf.id.store).low_shelves += 1;
        }
        sites.into_values().filter(|s| self.serves(&s.store)).collect()
    }

    /// [`Fleet::site_summaries`], and the stores other sites of the chain
    /// serve, as they last said (headquarters' view of the chain). A
    /// store's own word wins over what this site holds of it.
    pub fn site_summaries_with_peers(&self) -> Vec<SiteSummary> {
        let mut sites: BTreeMap<StoreId, SiteSummary> = self.site_summaries().into_iter().map(|s| (s.store.clone(), s)).collect();
        if self.rules.site.is_none() {
            for summary in self.peer_summaries() {
                sites.insert(summary.store.clone(), summary.clone());
            }
        }
        sites.into_values().collect()
    }

    /// Whether `store` is one this coordinator serves.
    pub(super) fn serves(&self, store: &StoreId) -> bool {
        self.rules.site.as_ref().is_none_or(|site| site == store)
    }
}

/// The summary of `store`, created empty.
fn summary<'a>(sites: &'a mut BTreeMap<StoreId, SiteSummary>, store: &StoreId) -> &'a mut SiteSummary {
    sites.entry(store.clone()).or_insert_with(|| SiteSummary {
        store: store.clone(),
        robots: 0,
        robots_online: 0,
        open_jobs: 0,
        low_shelves: 0,
        last_contact_ms: None,
    })
}

fn not_this_site(site: &StoreId, store: &StoreId) -> String {
    format!("this coordinator serves store {site} only (serve --site {site}); store {store} has its own coordinator")
}
