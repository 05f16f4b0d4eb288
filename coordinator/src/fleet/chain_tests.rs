//! The chain's rules at the fleet: two sites exchanging what they hold as
//! their links would carry it (announce, index, versions, counts), with no
//! network.

use super::tests::{rules, samples, sid, T0};
use super::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::site_to_site::{SiteQuery, SiteReply};
use protocol::*;
use skill_store::MemoryStorage;

fn site(name: &str, store: Arc<dyn Storage>) -> Fleet {
    let rules = FleetRules { site: (name != "hq").then(|| sid(name)), chain_site: sid(name), ..rules() };
    let mut fleet = Fleet::load(store, rules, Arc::default(), T0).unwrap();
    fleet.set_chain_linked();
    fleet
}

fn empty_site(name: &str) -> Fleet {
    site(name, Arc::new(MemoryStorage::new()))
}

fn taught(store: &str, version: u32, columns: u8) -> ShelfProgram {
    let mut program = samples()[0].clone();
    program.version = version;
    program.provenance.store = sid(store);
    program.provenance.taught_at_ms = T0 + u64::from(columns);
    program.provenance.parent_version = version.checked_sub(1).filter(|v| *v > 0);
    program.goal.columns = columns;
    program
}

fn upload(fleet: &mut Fleet, program: ShelfProgram) {
    let (reply, _) = fleet.handle_request(Request::UploadProgram(program), T0);
    assert!(matches!(reply, Reply::ProgramStored(_)), "{reply:?}");
}

/// One anti-entropy pass from `from` to `to`, as the link runs it: `to`
/// hears `from`'s announcement, asks for what it lacks, then for newer
/// counts. Returns what the versions did.
fn sync(to: &mut Fleet, from: &Fleet) -> ChainMerge {
    let from_site = from.chain_site().clone();
    // Heard twice: the index is asked for once a difference stays.
    to.chain_heard(from.chain_announce(T0), T0);
    let wants = to.chain_heard(from.chain_announce(T0), T0);
    let mut merge = ChainMerge::default();
    if wants.index {
        let SiteReply::Index(index) = from.chain_answer(&SiteQuery::Index) else { panic!() };
        for page in to.chain_missing(&index).chunks(protocol::messages::site_to_site::MAX_VERSIONS_PER_QUERY) {
            let SiteReply::Versions(versions) = from.chain_answer(&SiteQuery::Versions(page.to_vec())) else { panic!() };
            let m = to.chain_receive(versions, &from_site);
            merge.adopted += m.adopted;
            merge.siblings += m.siblings;
            merge.known += m.known;
            merge.deferred += m.deferred;
        }
    }
    if wants.prior {
        let SiteReply::Prior(counts) = from.chain_answer(&SiteQuery::Prior) else { panic!() };
        to.chain_counts(counts, &from_site);
    }
    merge
}

#[test]
fn a_program_taught_at_a_store_becomes_usable_at_headquarters_and_the_next_store() {
    let mut store_a = empty_site("store-a");
    let mut hq = empty_site("hq");
    let mut store_b = empty_site("store-b");
    upload(&mut store_a, taught("store-a", 1, 3));
    assert_eq!(store_a.take_chain_publications().len(), 1);
    assert_eq!(sync(&mut hq, &store_a).adopted, 1);
    assert_eq!(sync(&mut store_b, &hq).adopted, 1);
    let Reply::Program(at_b) = store_b.handle_request(Request::GetProgram { id: samples()[0].id.clone(), version: None }, T0).0 else { panic!() };
    assert_eq!((at_b.provenance.store.as_str(), at_b.goal.columns), ("store-a", 3));
    // Adopted versions are not published again, and a second pass has
    // nothing to do.
    assert!(hq.take_chain_publications().is_empty());
    assert_eq!(hq.chain_heard(store_a.chain_announce(T0), T0), ChainWants::default());
    assert_eq!(store_b.chain_status().fingerprint, store_a.chain_status().fingerprint);
    assert!(store_b.chain_status().peers.iter().all(|p| p.in_step));
}

#[test]
fn the_same_version_made_at_two_sites_during_a_cut_is_kept_twice_and_named() {
    let mut store_a = empty_site("store-a");
    let mut hq = empty_site("hq");
    upload(&mut store_a, taught("store-a", 1, 3));
    sync(&mut hq, &store_a);
    // The WAN link is cut: each side makes its own version 2.
    upload(&mut store_a, taught("store-a", 2, 4));
    upload(&mut hq, taught("hq", 2, 5));
    // Healed: each pulls from the other.
    assert_eq!(sync(&mut hq, &store_a).siblings, 1);
    assert_eq!(sync(&mut store_a, &hq).siblings, 1);
    for fleet in [&hq, &store_a] {
        let status = fleet.chain_status();
        assert_eq!(status.conflicts.len(), 1, "{status:?}");
        let conflict = &status.conflicts[0];
        assert_eq!((conflict.program.as_str(), conflict.version), ("tin-cans", 2));
        let mut origins: Vec<&str> = conflict.origins.iter().map(|s| s.as_str()).collect();
        origins.sort();
        assert_eq!(origins, ["hq", "store-a"]);
        // Each runs its own until an admin settles it.
        assert_eq!(conflict.running, *fleet.chain_site());
    }
    assert_eq!(hq.chain_status().fingerprint, store_a.chain_status().fingerprint);
    // A version 3 made on either side after the heal is the next everywhere.
    upload(&mut hq, taught("hq", 3, 2));
    assert_eq!(sync(&mut store_a, &hq).adopted, 1);
}

#[test]
fn a_difference_heard_once_asks_for_nothing_a_steady_one_for_the_index() {
    let mut store_a = empty_site("store-a");
    let mut hq = empty_site("hq");
    assert!(!hq.chain_heard(store_a.chain_announce(T0), T0).index, "the same (empty) library");
    upload(&mut store_a, taught("store-a", 1, 3));
    assert!(!hq.chain_heard(store_a.chain_announce(T0 + 1_000), T0 + 1_000).index, "the version itself may be on its way");
    assert!(hq.chain_heard(store_a.chain_announce(T0 + 2_000), T0 + 2_000).index);
    // Heard again after a silence (its link was down): asked at once.
    upload(&mut store_a, taught("store-a", 2, 4));
    assert!(hq.chain_heard(store_a.chain_announce(T0 + 40_000), T0 + 40_000).index);
}

#[test]
fn a_version_whose_predecessor_has_not_come_waits_for_it() {
    let mut store_a = empty_site("store-a");
    let mut hq = empty_site("hq");
    upload(&mut store_a, taught("store-a", 1, 3));
    upload(&mut store_a, taught("store-a", 2, 4));
    // Only version 2 comes first (it was published; version 1 went by).
    let merge = hq.chain_receive(vec![taught("store-a", 2, 4)], &sid("store-a"));
    assert_eq!((merge.adopted, merge.deferred), (0, 1));
    // The next index pass brings both, in order.
    assert_eq!(sync(&mut hq, &store_a).adopted, 2);
}

#[test]
fn bad_versions_and_counts_in_another_sites_name_are_refused_and_counted() {
    let mut hq = empty_site("hq");
    let mut bad = taught("store-a", 1, 3);
    bad.goal.columns = 0;
    assert_eq!(hq.chain_receive(vec![bad], &sid("store-a")).refused, 1);
    let forged = messages::site_to_site::SiteCounts { site: sid("store-b"), revision: 9, counts: vec![1; hq.space.len()] };
    hq.chain_counts(forged, &sid("store-a"));
    assert_eq!(Metrics::get(&hq.metrics().chain_rejected), 2);
    assert_eq!(hq.prior().programs_learned, 0);
}

#[test]
fn siblings_of_one_version_are_bounded() {
    let mut hq = empty_site("hq");
    hq.chain_receive(vec![taught("store-a", 1, 3)], &sid("store-a"));
    let flood: Vec<ShelfProgram> = (0..20u64)
        .map(|i| {
            let mut p = taught("store-a", 1, 3);
            p.provenance.taught_at_ms += i + 1;
            p
        })
        .collect();
    let merge = hq.chain_receive(flood, &sid("store-a"));
    assert_eq!((merge.siblings, merge.refused), (7, 13));
    assert_eq!(Metrics::get(&hq.metrics().chain_rejected), 13);
}

#[test]
fn the_prior_sums_each_sites_own_counts_once_even_after_a_reconnect() {
    let mut store_a = empty_site("store-a");
    let mut store_b = empty_site("store-b");
    let mut hq = empty_site("hq");
    upload(&mut store_a, taught("store-a", 1, 3));
    let mut soap = samples()[0].clone();
    soap.id = ProgramId::new("soap").unwrap();
    soap.provenance.store = sid("store-b");
    upload(&mut store_b, soap);
    sync(&mut hq, &store_a);
    sync(&mut hq, &store_b);
    // Each site's own: store-a the cans, store-b the soap, hq none.
    assert_eq!(hq.prior().programs_learned, 2);
    assert_eq!(store_a.prior().programs_learned, 1);
    let before = hq.prior().clone();
    // Store-a's link drops and comes back: it is heard again, nothing
    // changes.
    sync(&mut hq, &store_a);
    assert_eq!(hq.prior(), &before);
    // Every site ends with the same prior.
    sync(&mut store_a, &hq);
    sync(&mut store_a, &store_b);
    sync(&mut store_b, &store_a);
    sync(&mut store_b, &hq);
    assert_eq!(store_a.prior().probabilities, hq.prior().probabilities);
    assert_eq!(store_b.prior().probabilities, hq.prior().probabilities);
}

#[test]
fn a_restarted_site_keeps_its_siblings_adoptions_and_counts_revision() {
    let storage: Arc<dyn Storage> = Arc::new(MemoryStorage::new());
    let mut hq = site("hq", storage.clone());
    let mut store_a = empty_site("store-a");
    upload(&mut store_a, taught("store-a", 1, 3));
    sync(&mut hq, &store_a);
    upload(&mut store_a, taught("store-a", 2, 4));
    upload(&mut hq, taught("hq", 2, 5));
    sync(&mut hq, &store_a);
    let before = hq.chain_status();
    let revision = hq.chain_announce(T0).prior_revision;
    drop(hq);
    let again = site("hq", storage.clone());
    assert_eq!(again.chain_status().fingerprint, before.fingerprint);
    assert_eq!(again.chain_status().conflicts, before.conflicts);
    assert_eq!(again.chain_announce(T0).prior_revision, revision);
    assert_eq!(storage.adopted_programs().unwrap().len(), 1);
}

#[test]
fn headquarters_lists_the_stores_the_other_sites_serve() {
    let mut hq = empty_site("hq");
    let mut store_a = empty_site("store-a");
    store_a.set_layout(StoreLayout::uniform(sid("store-a"), 2, 2, 1, ShelfGeometry::default())).unwrap();
    sync(&mut hq, &store_a);
    let Reply::Sites(sites) = hq.handle_request(Request::ListSites, T0).0 else { panic!() };
    assert!(sites.iter().any(|s| s.store.as_str() == "store-a"), "{sites:?}");
}
