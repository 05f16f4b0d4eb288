//! The chain demo (`fleet-demo --sites N`): headquarters and N stores on
//! one machine, each store a coordinator of its own (`--site`) with its
//! simulated robots, each linked to headquarters' chain router through a
//! WAN link the demo controls. Headquarters holds the sample programs;
//! the stores get them over the chain, then restock. With `--wan-cut-s`
//! the first store's link is cut for that long: the store goes on
//! restocking, both sides teach meanwhile (one program each, and each a
//! new version of the same program: a conflict), and after the heal the
//! demo measures how long the libraries take to converge.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use coordinator::config::{ChainConfig, LinkSecurity};
use coordinator::{CoordinatorConfig, CoordinatorHandle};
use fleet_link::LinkError;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::*;
use serde::Serialize;

use crate::error::DemoError;
use crate::run::{Demo, DemoOptions};
use crate::wan::WanLink;

/// Headquarters' name in the chain.
pub const HQ: &str = "hq";

#[derive(Debug, Clone)]
pub struct ChainDemoOptions {
    /// Stores in the chain (besides headquarters).
    pub sites: usize,
    pub robots_per_site: usize,
    pub jobs_per_site: usize,
    pub data_dir: PathBuf,
    /// The stores' robot links (tls/ or tcp/, port 0).
    pub listen: String,
    pub seconds_per_item: f64,
    /// Headquarters' dashboard; `None`: none.
    pub http: Option<String>,
    /// Cut the first store's WAN link for this long (`None`: no cut),
    /// starting `cut_after` after every store is up.
    pub wan_cut: Option<Duration>,
    pub cut_after: Duration,
    pub exit_after: Option<Duration>,
    pub announce_ms: u64,
}

/// One site at the end of the run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SiteReport {
    pub site: String,
    pub robots: usize,
    pub jobs_completed: usize,
    pub library_versions: u32,
    pub conflicts: usize,
    /// Bytes over its WAN link (stores), each way.
    pub wan_bytes_up: u64,
    pub wan_bytes_down: u64,
}

/// The chain demo's final line.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ChainReport {
    pub sites: Vec<SiteReport>,
    pub cut_store: Option<String>,
    pub wan_cut_s: f64,
    /// Jobs the cut store completed while its link was down.
    pub jobs_completed_during_cut: usize,
    /// Program versions taught at the cut store and at headquarters while
    /// the link was down.
    pub programs_taught_during_cut: usize,
    /// Every site's library ended equal (the same fingerprint).
    pub library_converged: bool,
    /// From the heal to every library equal.
    pub convergence_s: Option<f64>,
    /// Conflicts (one version made at two sites) headquarters names.
    pub conflicts: usize,
    pub elapsed_s: f64,
}

/// Waits until the coordinator holds program `id` (it comes over the
/// chain), at most `limit`.
pub async fn await_program(session: &zenoh::Session, id: &ProgramId, limit: Duration) -> Result<ProgramRef, LinkError> {
    let started = Instant::now();
    loop {
        match fleet_link::request::<ShelfProgram>(session, &Request::GetProgram { id: id.clone(), version: None }, Duration::from_secs(5)).await {
            Ok(program) => return Ok(program.reference()),
            Err(LinkError::Refused { kind: ErrorKind::NotFound, .. }) if started.elapsed() < limit => tokio::time::sleep(Duration::from_millis(200)).await,
            Err(e) => return Err(e),
        }
    }
}

/// A running chain: headquarters, and each store with its WAN link.
pub struct Chain {
    pub hq: CoordinatorHandle,
    pub stores: Vec<ChainStore>,
}

/// One store of a running chain.
pub struct ChainStore {
    pub name: String,
    /// Its link to headquarters.
    pub wan: WanLink,
    demo: Demo,
}

impl ChainStore {
    /// The store's own coordinator.
    pub fn coordinator(&self) -> &CoordinatorHandle {
        &self.demo.coordinator
    }
}

impl Chain {
    /// Headquarters with the sample programs, then each store: its WAN
    /// link, its coordinator and robots, its layout.
    pub async fn start(options: &ChainDemoOptions) -> Result<Self, DemoError> {
        let hq = start_headquarters(options).await?;
        for program in crate::programs::sample_programs() {
            upload_if_missing(&hq, ShelfProgram { provenance: Provenance { store: store_id(HQ), ..program.provenance.clone() }, ..program }).await?;
        }
        let upstream = hq.chain_endpoints[0].trim_start_matches("tcp/").parse().map_err(|e| DemoError::Agent(format!("headquarters' chain endpoint: {e}")))?;
        let mut stores = Vec::new();
        for i in 1..=options.sites {
            let name = format!("store-{i}");
            let wan = WanLink::start(upstream).await.map_err(|e| DemoError::Agent(format!("WAN link: {e}")))?;
            let demo = Demo::start(DemoOptions {
                robots: options.robots_per_site,
                jobs: options.jobs_per_site,
                data_dir: options.data_dir.join(&name),
                listen: options.listen.clone(),
                seconds_per_item: options.seconds_per_item,
                http: None,
                stores: vec![name.clone()],
                site: Some(name.clone()),
                chain: Some(ChainConfig { connect: vec![wan.endpoint()], announce_ms: options.announce_ms, ..ChainConfig::default() }),
                ..DemoOptions::default()
            })
            .await?;
            demo.set_up_stores().await?;
            println!("{name}: linked to headquarters over its WAN link ({})", wan.endpoint());
            stores.push(ChainStore { name, wan, demo });
        }
        Ok(Chain { hq, stores })
    }

    /// Each store submits its jobs, over the programs headquarters shared.
    pub async fn submit_jobs(&self) -> Result<(), DemoError> {
        for store in &self.stores {
            let jobs = store.demo.submit_jobs().await?;
            println!("{}: {} job(s) over the programs headquarters shared", store.name, jobs.len());
        }
        Ok(())
    }

    /// Whether every site's library has headquarters' fingerprint.
    pub async fn converged(&self) -> bool {
        let Some(reference) = chain_status(&self.hq).await.map(|c| c.fingerprint) else { return false };
        for store in &self.stores {
            if chain_status(store.coordinator()).await.map(|c| c.fingerprint) != Some(reference.clone()) {
                return false;
            }
        }
        true
    }

    pub async fn stop(self) -> Result<(), DemoError> {
        for store in self.stores {
            store.demo.stop().await?;
        }
        self.hq.shutdown().await?;
        Ok(())
    }
}

/// Runs the chain demo until `exit_after` or `shutdown`.
pub async fn run_chain_demo(options: ChainDemoOptions, shutdown: impl std::future::Future<Output = ()>) -> Result<ChainReport, DemoError> {
    let started = Instant::now();
    tokio::pin!(shutdown);
    let chain = Chain::start(&options).await?;
    chain.submit_jobs().await?;
    let mut follow = Follow::default();
    let mut cut = CutRecord::default();
    let up_at = Instant::now();
    let mut poll = tokio::time::interval(Duration::from_millis(500));
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = poll.tick() => {}
        }
        for store in &chain.stores {
            let cut_off_now = cut.cutting && cut.store.as_ref() == Some(&store.name);
            follow.poll(&store.name, store.coordinator(), cut_off_now).await;
        }
        if let (Some(length), Some(first)) = (options.wan_cut, chain.stores.first()) {
            let since_up = up_at.elapsed();
            if !cut.done && !cut.cutting && since_up >= options.cut_after {
                first.wan.cut();
                cut.cutting = true;
                cut.store = Some(first.name.clone());
                println!("{}: WAN link cut for {} s; the store restocks on its own, both sides teach", first.name, length.as_secs_f64());
                cut.taught = teach_during_cut(&chain.hq, first.coordinator(), &first.name).await?;
                submit_cut_job(first.coordinator(), &first.name).await;
            } else if cut.cutting && since_up >= options.cut_after + length {
                first.wan.heal();
                cut.cutting = false;
                cut.done = true;
                cut.healed_at = Some(Instant::now());
                println!("{}: WAN link healed", first.name);
            }
            if let (Some(healed), None) = (cut.healed_at, cut.converged_after) {
                if chain.converged().await {
                    cut.converged_after = Some(healed.elapsed());
                    println!("every library converged {:.1} s after the heal", healed.elapsed().as_secs_f64());
                }
            }
        }
        if options.exit_after.is_some_and(|limit| started.elapsed() >= limit) {
            break;
        }
    }
    let library_converged = chain.converged().await;
    let hq_chain = chain_status(&chain.hq).await;
    let mut sites = vec![SiteReport {
        site: HQ.into(),
        robots: 0,
        jobs_completed: 0,
        library_versions: hq_chain.as_ref().map_or(0, |c| c.library_versions),
        conflicts: hq_chain.as_ref().map_or(0, |c| c.conflicts.len()),
        wan_bytes_up: 0,
        wan_bytes_down: 0,
    }];
    for store in &chain.stores {
        let status = chain_status(store.coordinator()).await;
        let (up, down) = store.wan.carried();
        sites.push(SiteReport {
            site: store.name.clone(),
            robots: options.robots_per_site,
            jobs_completed: follow.completed(&store.name),
            library_versions: status.as_ref().map_or(0, |c| c.library_versions),
            conflicts: status.as_ref().map_or(0, |c| c.conflicts.len()),
            wan_bytes_up: up,
            wan_bytes_down: down,
        });
    }
    let report = ChainReport {
        conflicts: sites[0].conflicts,
        sites,
        cut_store: cut.store.clone(),
        wan_cut_s: options.wan_cut.map_or(0.0, |d| d.as_secs_f64()),
        jobs_completed_during_cut: follow.during_cut,
        programs_taught_during_cut: cut.taught,
        library_converged,
        convergence_s: cut.converged_after.map(|d| (d.as_secs_f64() * 1000.0).round() / 1000.0),
        elapsed_s: (started.elapsed().as_secs_f64() * 1000.0).round() / 1000.0,
    };
    chain.stop().await?;
    Ok(report)
}

/// What the cut did.
#[derive(Default)]
struct CutRecord {
    cutting: bool,
    done: bool,
    store: Option<String>,
    taught: usize,
    healed_at: Option<Instant>,
    converged_after: Option<Duration>,
}

/// Each store's jobs as last seen, to count completions (and those while
/// the cut store's link was down).
#[derive(Default)]
struct Follow {
    states: BTreeMap<(String, JobId), JobStateKind>,
    /// Stores polled once: what that first poll found ended before (a
    /// kept data folder's jobs) is not counted.
    primed: std::collections::BTreeSet<String>,
    /// Per store, the jobs completed while followed.
    completed: BTreeMap<String, usize>,
    during_cut: usize,
}

impl Follow {
    async fn poll(&mut self, store: &str, coordinator: &CoordinatorHandle, cut_now: bool) {
        let Ok(Reply::Jobs(page)) = coordinator.call(Request::ListJobs(JobQuery::page(0, MAX_JOB_PAGE))).await else { return };
        let primed = !self.primed.insert(store.to_string());
        for record in page.jobs {
            let kind = record.state.kind();
            let before = self.states.insert((store.to_string(), record.job.id.clone()), kind);
            // A job can be scheduled and done between two polls: first
            // seen completed, it completed now.
            let newly = before.map_or(primed, |b| b != JobStateKind::Completed);
            if kind == JobStateKind::Completed && newly {
                println!("{store}: {} completed ({}/{} placed)", record.job.id, record.progress.placed, record.progress.total);
                *self.completed.entry(store.to_string()).or_default() += 1;
                if cut_now {
                    self.during_cut += 1;
                }
            }
        }
    }

    fn completed(&self, store: &str) -> usize {
        self.completed.get(store).copied().unwrap_or(0)
    }
}

fn store_id(name: &str) -> StoreId {
    StoreId::new(name).expect("a valid id")
}

async fn start_headquarters(options: &ChainDemoOptions) -> Result<CoordinatorHandle, DemoError> {
    let config = CoordinatorConfig {
        data_dir: options.data_dir.join(HQ),
        listen: vec!["tcp/127.0.0.1:0".into()],
        link_security: LinkSecurity::None,
        http: options.http.clone(),
        chain: Some(ChainConfig { name: Some(HQ.into()), listen: vec!["tcp/127.0.0.1:0".into()], announce_ms: options.announce_ms, ..ChainConfig::default() }),
        ..CoordinatorConfig::default()
    };
    let hq = coordinator::start(config).await?;
    println!("headquarters: chain router on {}", hq.chain_endpoints.join(", "));
    if let Some(addr) = hq.http_addr {
        let credentials = options.data_dir.join(HQ).join("credentials");
        let tokens = crate::run::write_tokens(&hq, &credentials).await?;
        println!("headquarters' dashboard: http://{addr}/#chain (sign in with the operator token in {})", tokens.display());
    }
    Ok(hq)
}

async fn upload_if_missing(at: &CoordinatorHandle, program: ShelfProgram) -> Result<(), DemoError> {
    if let Reply::Program(_) = at.call(Request::GetProgram { id: program.id.clone(), version: None }).await? {
        return Ok(());
    }
    match at.call(Request::UploadProgram(program)).await? {
        Reply::ProgramStored(reference) => {
            println!("headquarters: program {reference} stored, for every store");
            Ok(())
        }
        other => Err(DemoError::Agent(format!("a sample program was refused: {other:?}"))),
    }
}

/// While the link is down: the store teaches a program of its own and a
/// new version of the cereal boxes, headquarters the same (another goal);
/// returns how many versions were taught.
async fn teach_during_cut(hq: &CoordinatorHandle, store: &CoordinatorHandle, store_name: &str) -> Result<usize, DemoError> {
    let mut taught = 0;
    for (at, site, columns) in [(store, store_name, 4u8), (hq, HQ, 2u8)] {
        let Reply::Program(boxes) = at.call(Request::GetProgram { id: ProgramId::new("cereal-boxes").expect("valid id"), version: None }).await? else {
            continue;
        };
        let provenance = Provenance { store: store_id(site), taught_at_ms: now_ms(), parent_version: Some(boxes.version), ..boxes.provenance.clone() };
        let next = ShelfProgram { version: boxes.version + 1, goal: Arrangement { columns, ..boxes.goal }, provenance: provenance.clone(), ..boxes.clone() };
        let own = ShelfProgram {
            id: ProgramId::new(format!("boxes-of-{site}")).expect("valid id"),
            version: 1,
            provenance: Provenance { parent_version: None, ..provenance },
            ..boxes
        };
        for program in [next, own] {
            let reference = program.reference();
            if let Reply::ProgramStored(_) = at.call(Request::UploadProgram(program)).await? {
                println!("{site}: taught {reference} during the cut");
                taught += 1;
            }
        }
    }
    Ok(taught)
}

/// A fill the store's manager schedules during the cut (a row of cereal
/// boxes on a board of its own), so there is work to finish while cut off.
async fn submit_cut_job(coordinator: &CoordinatorHandle, store: &str) {
    let spec = JobSpec {
        store: store_id(store),
        shelf: ShelfLocation { aisle: 5, bay: 4, board: 3, geometry: ShelfGeometry::default() },
        program: ProgramId::new("cereal-boxes").expect("valid id"),
        program_version: None,
        quantity: Quantity::Fill,
        priority: 9,
        not_before_ms: None,
        deadline_ms: None,
    };
    match coordinator.call(Request::SubmitJob(spec)).await {
        Ok(Reply::JobAccepted(id)) => println!("{store}: {id} scheduled during the cut"),
        other => println!("{store}: the job scheduled during the cut was refused: {other:?}"),
    }
}

pub async fn chain_status(at: &CoordinatorHandle) -> Option<ChainStatus> {
    match at.call(Request::GetChain).await {
        Ok(Reply::Chain(status)) => Some(status),
        _ => None,
    }
}
