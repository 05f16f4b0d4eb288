//! `bench-chain`: a chain on one machine (headquarters, N stores with
//! their robots, each store behind a WAN link of its own), measured as a
//! chain's operator would ask:
//!
//! - how long a program taught at one site takes to be usable at every
//!   other (the other sites answer for it: stored and durable there), p50
//!   and p99 over the samples, taught at the stores in turn;
//! - bytes per store per hour over its WAN link, idle (robots at work on
//!   their site, nobody teaching) and busy (a program taught every
//!   `teach_every`);
//! - after a cut of the first store's link, with both sides teaching, the
//!   time from the heal until every library is equal;
//! - the process's memory per site (its resident set after the run, less
//!   before the chain started, over the sites: every site runs in this
//!   process);
//! - beside it, the peer: a raw Zenoh put from a session behind a WAN link
//!   to a subscriber at headquarters' router, the same hop a version takes.

use std::time::{Duration, Instant};

use coordinator::CoordinatorHandle;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::*;
use serde::Serialize;

use crate::chain::{Chain, ChainDemoOptions, HQ};
use crate::error::DemoError;
use crate::wan::WanLink;

#[derive(Debug, Clone)]
pub struct ChainBenchOptions {
    pub chain: ChainDemoOptions,
    /// Programs taught to time how long each takes to be usable everywhere.
    pub samples: usize,
    pub teach_every: Duration,
    pub idle: Duration,
    pub cut: Duration,
}

#[derive(Debug, Clone, Serialize)]
pub struct Percentiles {
    pub samples: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Percentiles {
    fn of(mut values: Vec<f64>) -> Self {
        values.sort_by(f64::total_cmp);
        let at = |q: f64| values.get(((values.len() as f64 * q).ceil() as usize).saturating_sub(1)).copied().unwrap_or(f64::NAN);
        let round = |v: f64| (v * 1000.0).round() / 1000.0;
        Percentiles { samples: values.len(), p50_ms: round(at(0.5)), p99_ms: round(at(0.99)), max_ms: round(values.last().copied().unwrap_or(f64::NAN)) }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ChainBenchReport {
    pub sites: usize,
    pub robots_per_site: usize,
    /// From the upload at one store to the version answered at every
    /// other site.
    pub usable_everywhere: Percentiles,
    /// Not usable everywhere within 30 s.
    pub not_usable_within_30_s: usize,
    /// Both directions, mean over the stores.
    pub wan_bytes_per_store_per_hour_idle: u64,
    pub wan_bytes_per_store_per_hour_busy: u64,
    pub cut_s: f64,
    pub convergence_after_cut_s: Option<f64>,
    pub rss_mib_before: f64,
    pub rss_mib_after: f64,
    pub rss_mib_per_site: f64,
    /// The peer: a raw Zenoh put across one WAN link to headquarters'
    /// router and a subscriber there.
    pub raw_zenoh_one_way: Percentiles,
}

/// Runs the benchmark.
pub async fn bench_chain(options: ChainBenchOptions) -> Result<ChainBenchReport, DemoError> {
    let rss_before = rss_mib();
    let chain = Chain::start(&options.chain).await?;
    // The stores have the samples before anything is measured.
    chain.submit_jobs().await?;
    let wan_total = |chain: &Chain| chain.stores.iter().map(|s| s.wan.carried().0 + s.wan.carried().1).sum::<u64>();
    let per_hour = |bytes: u64, took: Duration, stores: usize| (bytes as f64 * 3600.0 / took.as_secs_f64() / stores.max(1) as f64) as u64;

    // Idle: robots on their sites, the chain announcing only.
    let (before, idle_started) = (wan_total(&chain), Instant::now());
    tokio::time::sleep(options.idle).await;
    let idle = per_hour(wan_total(&chain) - before, idle_started.elapsed(), chain.stores.len());

    // Busy: a program taught every `teach_every`, at the stores in turn,
    // each timed until every other site answers for it.
    let (before, busy_started) = (wan_total(&chain), Instant::now());
    let mut latencies = Vec::new();
    let mut missed = 0;
    for k in 0..options.samples {
        let next = busy_started + options.teach_every * k as u32;
        tokio::time::sleep_until(next.into()).await;
        let origin = &chain.stores[k % chain.stores.len()];
        let id = ProgramId::new(format!("bench-{}-{k}", origin.name)).expect("valid id");
        let program = taught(&id, &origin.name);
        let started = Instant::now();
        if !matches!(origin.coordinator().call(Request::UploadProgram(program)).await?, Reply::ProgramStored(_)) {
            return Err(DemoError::Agent(format!("{id} was refused at {}", origin.name)));
        }
        let others: Vec<&CoordinatorHandle> =
            std::iter::once(&chain.hq).chain(chain.stores.iter().filter(|s| s.name != origin.name).map(|s| s.coordinator())).collect();
        match usable_everywhere(&others, &id, Duration::from_secs(30)).await {
            true => latencies.push(started.elapsed().as_secs_f64() * 1000.0),
            false => missed += 1,
        }
    }
    let busy = per_hour(wan_total(&chain) - before, busy_started.elapsed(), chain.stores.len());

    // A cut of the first store's link, both sides teaching, then the heal.
    let first = &chain.stores[0];
    first.wan.cut();
    for (at, site) in [(first.coordinator(), first.name.as_str()), (&chain.hq, HQ)] {
        let id = ProgramId::new(format!("cut-{site}")).expect("valid id");
        at.call(Request::UploadProgram(taught(&id, site))).await?;
    }
    tokio::time::sleep(options.cut).await;
    first.wan.heal();
    let healed = Instant::now();
    let mut convergence = None;
    while healed.elapsed() < Duration::from_secs(120) {
        if chain.converged().await {
            convergence = Some((healed.elapsed().as_secs_f64() * 1000.0).round() / 1000.0);
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let raw = raw_zenoh_one_way(&chain.hq, 200).await?;
    let rss_after = rss_mib();
    let report = ChainBenchReport {
        sites: chain.stores.len() + 1,
        robots_per_site: options.chain.robots_per_site,
        usable_everywhere: Percentiles::of(latencies),
        not_usable_within_30_s: missed,
        wan_bytes_per_store_per_hour_idle: idle,
        wan_bytes_per_store_per_hour_busy: busy,
        cut_s: options.cut.as_secs_f64(),
        convergence_after_cut_s: convergence,
        rss_mib_before: rss_before,
        rss_mib_after: rss_after,
        rss_mib_per_site: ((rss_after - rss_before) / (chain.stores.len() + 1) as f64 * 10.0).round() / 10.0,
        raw_zenoh_one_way: raw,
    };
    chain.stop().await?;
    Ok(report)
}

/// A program version taught at `site` (the demo's cereal boxes, renamed).
fn taught(id: &ProgramId, site: &str) -> ShelfProgram {
    let mut program = crate::programs::sample_programs().remove(1);
    program.id = id.clone();
    program.provenance.store = StoreId::new(site).expect("valid id");
    program.provenance.taught_at_ms = now_ms();
    program
}

/// Whether every one of `sites` answers for `id` within `limit`.
async fn usable_everywhere(sites: &[&CoordinatorHandle], id: &ProgramId, limit: Duration) -> bool {
    let started = Instant::now();
    let mut waiting: Vec<&CoordinatorHandle> = sites.to_vec();
    while started.elapsed() < limit {
        let mut still = Vec::new();
        for site in waiting {
            if !matches!(site.call(Request::GetProgram { id: id.clone(), version: Some(1) }).await, Ok(Reply::Program(_))) {
                still.push(site);
            }
        }
        if still.is_empty() {
            return true;
        }
        waiting = still;
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    false
}

/// The peer: `samples` raw puts from a router behind a WAN link of its own
/// to a subscriber on a client of headquarters' chain router, one way
/// (same clock).
async fn raw_zenoh_one_way(hq: &CoordinatorHandle, samples: usize) -> Result<Percentiles, DemoError> {
    let zenoh_error = |e: zenoh::Error| DemoError::Agent(format!("zenoh: {e}"));
    let upstream = hq.chain_endpoints[0].trim_start_matches("tcp/").parse().map_err(|e| DemoError::Agent(format!("{e}")))?;
    let wan = WanLink::start(upstream).await.map_err(|e| DemoError::Agent(format!("WAN link: {e}")))?;
    let sender = zenoh::open(fleet_link::chain_router_config(&[], &[wan.endpoint()], fleet_link::DEFAULT_LEASE_MS, None, None)?).await.map_err(zenoh_error)?;
    let receiver = zenoh::open(fleet_link::client_config(&hq.chain_endpoints, None, None)?).await.map_err(zenoh_error)?;
    let subscriber = receiver.declare_subscriber("shelf/bench/chain-raw").await.map_err(zenoh_error)?;
    // Let the subscription reach the sender's router.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let mut one_way = Vec::new();
    for _ in 0..samples {
        let sent = now_us();
        sender.put("shelf/bench/chain-raw", sent.to_be_bytes().to_vec()).await.map_err(zenoh_error)?;
        if let Ok(Ok(sample)) = tokio::time::timeout(Duration::from_secs(2), subscriber.recv_async()).await {
            let bytes = sample.payload().to_bytes();
            if let Ok(stamp) = <[u8; 8]>::try_from(&bytes[..]) {
                one_way.push((now_us() - u64::from_be_bytes(stamp)) as f64 / 1000.0);
            }
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let _ = (sender.close().await, receiver.close().await);
    Ok(Percentiles::of(one_way))
}

fn now_us() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// This process's resident set, MiB (0 where /proc is missing).
fn rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib: f64 = status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok()).unwrap_or(0.0);
    (kib / 1024.0 * 10.0).round() / 10.0
}
