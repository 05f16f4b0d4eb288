//! The chain's prior: each site's Dirichlet counts over the hypothesis
//! space (the goals its own confirmed programs chose), merged by keeping
//! each site's newest counts and summed over sites.
//!
//! A site sends its counts whole, with a revision it bumps on every change,
//! never increments: a count sent again after a reconnect, or one that
//! came by two routes, replaces the site's entry instead of adding to it,
//! so no site is ever counted twice.

use std::collections::BTreeMap;

use protocol::StoreId;

pub use protocol::messages::site_to_site::SiteCounts;

/// What a site knows of every site's counts.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChainPrior {
    by_site: BTreeMap<StoreId, SiteCounts>,
}

impl ChainPrior {
    /// Takes `update` if it is newer than what is held for its site;
    /// whether it changed anything.
    pub fn merge(&mut self, update: SiteCounts) -> bool {
        match self.by_site.get(&update.site) {
            Some(held) if held.revision >= update.revision => false,
            _ => {
                self.by_site.insert(update.site.clone(), update);
                true
            }
        }
    }

    /// Merges everything `other` holds.
    pub fn merge_all(&mut self, other: &ChainPrior) -> bool {
        let mut changed = false;
        for update in other.by_site.values() {
            changed |= self.merge(update.clone());
        }
        changed
    }

    /// The chain's counts: each site's newest, summed, over a space of
    /// `hypotheses` (a site's counts of another length are skipped: it
    /// runs another hypothesis space, and its counts mean nothing here).
    pub fn total(&self, hypotheses: usize) -> Vec<u32> {
        let mut total = vec![0u32; hypotheses];
        for site in self.by_site.values().filter(|s| s.counts.len() == hypotheses) {
            for (t, c) in total.iter_mut().zip(&site.counts) {
                *t = t.saturating_add(*c);
            }
        }
        total
    }

    /// The sites heard from.
    pub fn sites(&self) -> impl Iterator<Item = &SiteCounts> {
        self.by_site.values()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn counts(site: &str, revision: u64, counts: &[u32]) -> SiteCounts {
        SiteCounts { site: StoreId::new(site).unwrap(), revision, counts: counts.to_vec() }
    }

    #[test]
    fn a_site_heard_again_after_a_reconnect_counts_once() {
        let mut hq = ChainPrior::default();
        assert!(hq.merge(counts("store-a", 1, &[2, 0, 1])));
        assert!(hq.merge(counts("store-b", 4, &[0, 3, 0])));
        // store-a's link drops and comes back: it sends the same counts.
        assert!(!hq.merge(counts("store-a", 1, &[2, 0, 1])));
        assert_eq!(hq.total(3), [2, 3, 1]);
        // It taught one more meanwhile: its newest counts replace the old.
        assert!(hq.merge(counts("store-a", 2, &[3, 0, 1])));
        // An old message that took the long way round changes nothing.
        assert!(!hq.merge(counts("store-a", 1, &[2, 0, 1])));
        assert_eq!(hq.total(3), [3, 3, 1]);
        // A site on another hypothesis space is not summed in.
        hq.merge(counts("store-c", 1, &[9, 9]));
        assert_eq!(hq.total(3), [3, 3, 1]);
    }

    proptest! {
        /// Whatever order the updates arrive in, repeated or not, the total
        /// is the sum of each site's newest counts.
        #[test]
        fn the_total_is_each_sites_newest_whatever_the_order(
            updates in proptest::collection::vec((0..3usize, 1..6u64, proptest::collection::vec(0..5u32, 4)), 0..20),
            shuffle in proptest::collection::vec(0..20usize, 0..40),
        ) {
            let sites = ["store-a", "store-b", "hq"];
            // A site's counts for one revision are one value: the first drawn.
            let mut by_revision: BTreeMap<(usize, u64), Vec<u32>> = BTreeMap::new();
            for (site, revision, c) in &updates {
                by_revision.entry((*site, *revision)).or_insert_with(|| c.clone());
            }
            let mut expected = vec![0u32; 4];
            for site in 0..3 {
                if let Some((_, c)) = by_revision.range((site, 0)..=(site, u64::MAX)).next_back() {
                    for (e, v) in expected.iter_mut().zip(c) {
                        *e += v;
                    }
                }
            }
            let messages: Vec<SiteCounts> = by_revision.iter().map(|((site, revision), c)| counts(sites[*site], *revision, c)).collect();
            let mut prior = ChainPrior::default();
            // Delivered in a scrambled order, with repeats, then all once more.
            for i in shuffle {
                if let Some(m) = messages.get(i % messages.len().max(1)) {
                    prior.merge(m.clone());
                }
            }
            for m in messages.iter().rev() {
                prior.merge(m.clone());
            }
            prop_assert_eq!(prior.total(4), expected);
        }
    }
}
