//! A store's own coordinator (`serve --site STORE`): it serves that store
//! alone, so whatever names another store is refused with the reason, and
//! a robot of another store is not admitted.

use protocol::messages::client_to_coordinator::Request;
use protocol::{Member, StoreId};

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

    /// Whether `store` is one this coordinator serves.
    pub(super) fn serves(&self, store: &StoreId) -> bool {
        self.rules.site.as_ref().is_none_or(|site| site == store)
    }
}

fn not_this_site(site: &StoreId, store: &StoreId) -> String {
    format!("this coordinator serves store {site} only (serve --site {site}); store {store} has its own coordinator")
}
