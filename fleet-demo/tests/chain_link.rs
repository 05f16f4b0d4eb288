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
