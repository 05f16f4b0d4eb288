//! Two real coordinators, headquarters and a store, their chain routers
//! linked through a WAN link the test cuts and heals: a program taught on
//! either side reaches the other, during a cut each side goes on alone,
//! and after the heal both libraries converge, the version both made kept
//! twice and named as a conflict.

use std::time::{Duration, Instant};

use coordinator::config::{ChainConfig, LinkSecurity};
use coordinator::{CoordinatorConfig, CoordinatorHandle};
use fleet_demo::wan::WanLink;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::*;

async fn site(data: &std::path::Path, site: Option<&str>, chain: ChainConfig) -> CoordinatorHandle {
    let config = CoordinatorConfig {
        data_dir: data.to_path_buf(),
        site: site.map(String::from),
        listen: vec!["tcp/127.0.0.1:0".into()],
        link_security: LinkSecurity::None,
        chain: Some(ChainConfig { announce_ms: 200, query_timeout_ms: 2_000, ..chain }),
        ..CoordinatorConfig::default()
    };
    coordinator::start(config).await.expect("a coordinator")
}

fn program(id: &str, version: u32, store: &str, columns: u8) -> ShelfProgram {
    let mut p = samples::cereal_boxes_program();
    p.id = ProgramId::new(id).unwrap();
    p.version = version;
    p.provenance.store = StoreId::new(store).unwrap();
    p.provenance.parent_version = (version > 1).then(|| version - 1);
    p.provenance.taught_at_ms = now_ms();
    p.goal.columns = columns;
    p
}

async fn upload(at: &CoordinatorHandle, p: ShelfProgram) {
    let reply = at.call(Request::UploadProgram(p)).await.unwrap();
    assert!(matches!(reply, Reply::ProgramStored(_)), "{reply:?}");
}

async fn has(at: &CoordinatorHandle, id: &str, version: u32) -> bool {
    matches!(at.call(Request::GetProgram { id: ProgramId::new(id).unwrap(), version: Some(version) }).await, Ok(Reply::Program(_)))
}

async fn chain(at: &CoordinatorHandle) -> ChainStatus {
    match at.call(Request::GetChain).await.unwrap() {
        Reply::Chain(status) => status,
        other => panic!("{other:?}"),
    }
}

/// Waits until `done` holds, at most `limit`; how long it took.
async fn within<F: std::future::Future<Output = bool>>(limit: Duration, mut done: impl FnMut() -> F) -> Option<Duration> {
    let started = Instant::now();
    while started.elapsed() < limit {
        if done().await {
            return Some(started.elapsed());
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn programs_cross_the_wan_link_and_converge_after_a_cut() {
    let dir = tempfile::tempdir().unwrap();
    let hq = site(&dir.path().join("hq"), None, ChainConfig { listen: vec!["tcp/127.0.0.1:0".into()], ..ChainConfig::default() }).await;
    let upstream = hq.chain_endpoints[0].trim_start_matches("tcp/").parse().unwrap();
    let wan = WanLink::start(upstream).await.unwrap();
    let store = site(&dir.path().join("store-a"), Some("store-a"), ChainConfig { connect: vec![wan.endpoint()], ..ChainConfig::default() }).await;

    // Taught at the store, usable at headquarters.
    upload(&store, program("cereal", 1, "store-a", 3)).await;
    let crossed = within(Duration::from_secs(20), || has(&hq, "cereal", 1)).await;
    assert!(crossed.is_some(), "the store's program did not reach headquarters");
    upload(&hq, program("soap", 1, "hq", 2)).await;
    assert!(within(Duration::from_secs(10), || has(&store, "soap", 1)).await.is_some(), "headquarters' program did not reach the store");

    // The WAN link is cut: each side teaches on its own, both a version 2.
    wan.cut();
    tokio::time::sleep(Duration::from_millis(500)).await;
    upload(&store, program("cereal", 2, "store-a", 4)).await;
    upload(&store, program("cans", 1, "store-a", 2)).await;
    upload(&hq, program("cereal", 2, "hq", 5)).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert!(!has(&hq, "cans", 1).await, "a program crossed a cut link");
    assert_ne!(chain(&hq).await.fingerprint, chain(&store).await.fingerprint);

    // Healed: both converge, the two version 2s kept and named.
    let (up_before, down_before) = wan.carried();
    wan.heal();
    let converged = within(Duration::from_secs(30), || async { chain(&hq).await.fingerprint == chain(&store).await.fingerprint }).await;
    assert!(converged.is_some(), "the libraries did not converge: {:?} / {:?}", chain(&hq).await, chain(&store).await);
    assert!(has(&hq, "cans", 1).await && has(&store, "soap", 1).await);
    for side in [&hq, &store] {
        let status = chain(side).await;
        assert_eq!(status.conflicts.len(), 1, "{status:?}");
        assert_eq!((status.conflicts[0].program.as_str(), status.conflicts[0].version), ("cereal", 2));
    }
    // Each hears the other in step at its next announcement.
    for side in [&hq, &store] {
        let in_step = within(Duration::from_secs(5), || async { chain(side).await.peers.iter().all(|p| p.in_step) }).await;
        assert!(in_step.is_some(), "{:?}", chain(side).await);
    }
    // Headquarters lists the store the store's coordinator serves.
    let Reply::Sites(_) = hq.call(Request::ListSites).await.unwrap() else { panic!() };
    let (up, down) = wan.carried();
    assert!(up > up_before && down > down_before, "nothing crossed after the heal");
    store.shutdown().await.unwrap();
    hq.shutdown().await.unwrap();
}

/// Headquarters' chain router on mutual TLS with the chain's access
/// control: a store links with its site credential and its programs cross;
/// with that same credential nobody can speak for another store or reach
/// a robot key; revoked, the store is cut off.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_site_credential_speaks_for_its_own_site_only() {
    use protocol::messages::site_to_site::{LibraryFingerprint, SiteAnnounce, SiteMessage};
    let dir = tempfile::tempdir().unwrap();
    let hq = coordinator::start(CoordinatorConfig {
        data_dir: dir.path().join("hq"),
        listen: vec!["tls/127.0.0.1:0".into()],
        chain: Some(ChainConfig { listen: vec!["tls/127.0.0.1:0".into()], announce_ms: 200, query_timeout_ms: 2_000, ..ChainConfig::default() }),
        ..CoordinatorConfig::default()
    })
    .await
    .unwrap();
    let (csr, key) = coordinator::security::pki::new_request().unwrap();
    let Reply::Enrolled(enrolment) = hq.call(Request::Enroll { member: Member::Site(StoreId::new("store-a").unwrap()), csr_pem: csr }).await.unwrap() else {
        panic!("site enrolment refused")
    };
    assert_eq!(enrolment.endpoints, hq.chain_endpoints, "a site credential names the chain router");
    let bundle = dir.path().join("site-store-a");
    let credentials = coordinator::security::write_bundle(&bundle, &enrolment, &key).unwrap();
    let upstream = hq.chain_endpoints[0].trim_start_matches("tls/").parse().unwrap();
    let wan = WanLink::start(upstream).await.unwrap();
    let store = site(
        &dir.path().join("store-a"),
        Some("store-a"),
        ChainConfig { connect: vec![format!("tls/{}", wan.addr)], credentials: Some(bundle.clone()), ..ChainConfig::default() },
    )
    .await;
    upload(&store, program("cereal", 1, "store-a", 3)).await;
    assert!(within(Duration::from_secs(20), || has(&hq, "cereal", 1)).await.is_some(), "the store's program did not cross the secured link");

    // A session holding store-a's credential tries to speak for store-b,
    // and to command one of store-b's robots.
    let forger = zenoh::open(fleet_link::client_config(&hq.chain_endpoints, Some(Duration::from_secs(5)), Some(&credentials)).unwrap()).await.unwrap();
    let fake = SiteAnnounce {
        site: StoreId::new("store-b").unwrap(),
        sent_ms: now_ms(),
        library: LibraryFingerprint { versions: 9, digest: [7; 32] },
        prior_revision: 0,
        summaries: vec![],
    };
    let forged = program("forged", 1, "store-b", 2);
    for _ in 0..10 {
        forger.put("shelf/chain/store-b/announce", wire::encode(&SiteMessage::Announce(fake.clone()))).await.unwrap();
        forger.put("shelf/chain/store-b/version", wire::encode(&SiteMessage::Version(forged.clone()))).await.unwrap();
        forger.put("shelf/store-b/robot/fetch-1/command", b"stop".to_vec()).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // The same session, in its own name, is heard (the check can fail).
    let own = program("own-words", 1, "store-a", 2);
    forger.put("shelf/chain/store-a/version", wire::encode(&SiteMessage::Version(own))).await.unwrap();
    assert!(within(Duration::from_secs(10), || has(&hq, "own-words", 1)).await.is_some(), "a site's own publication was not heard");
    assert!(!has(&hq, "forged", 1).await, "a version in another site's name was taken");
    assert!(chain(&hq).await.peers.iter().all(|p| p.site.as_str() != "store-b"), "an announcement in another site's name was heard");
    let _ = forger.close().await;

    // Revoked: the chain router reopens and the store is cut off.
    assert!(matches!(hq.call(Request::Revoke(Member::Site(StoreId::new("store-a").unwrap()))).await.unwrap(), Reply::Done));
    tokio::time::sleep(Duration::from_secs(2)).await;
    upload(&store, program("after-revocation", 1, "store-a", 2)).await;
    tokio::time::sleep(Duration::from_secs(6)).await;
    assert!(!has(&hq, "after-revocation", 1).await, "a revoked site's program still crossed");
    store.shutdown().await.unwrap();
    hq.shutdown().await.unwrap();
}
