//! The operator commands: talk to a running coordinator over Zenoh and
//! print human tables, or JSON with `--json`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Args, Subcommand};
use coordinator::bundle::ProgramBundle;
use coordinator::client::Client;
use fleet_link::Credentials;
use goal_inference::prior::FLEET_SPACE;
use goal_inference::HypothesisSpace;
use protocol::{JobId, JobSpec, ProgramId, Quantity, RobotId, ShelfGeometry, ShelfLocation, StoreId};

#[derive(Args, Debug)]
pub struct Connection {
    /// The coordinator's Zenoh endpoint (default: the one the credentials
    /// name).
    #[arg(long, global = true)]
    connect: Vec<String>,
    /// The operator credential bundle to connect with (default:
    /// DATA/credentials/admin, which `serve` writes).
    #[arg(long, global = true)]
    credentials: Option<PathBuf>,
    /// The coordinator's data folder, for its operator credential.
    #[arg(long, global = true, default_value = "./shelf-data")]
    data: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long, global = true)]
    pub json: bool,
    /// Seconds to wait for the coordinator.
    #[arg(long, default_value_t = 5, global = true)]
    timeout_s: u64,
}

impl Connection {
    /// This connection, with `data` as the coordinator's data folder.
    pub fn with_data(mut self, data: PathBuf) -> Self {
        self.data = data;
        self
    }

    /// The credential bundle to use: the one given, else `serve`'s own in
    /// the data folder when there is one; none for a plain `tcp/` link.
    fn credentials(&self) -> anyhow::Result<Option<Credentials>> {
        if let Some(dir) = &self.credentials {
            return Ok(Some(Credentials::load(dir)?));
        }
        let default = self.data.join("credentials").join(coordinator::security::ADMIN_NAME);
        let plain = !self.connect.is_empty() && self.connect.iter().all(|e| e.starts_with("tcp/"));
        if plain || !default.join(fleet_link::credentials::INFO_FILE).exists() {
            return Ok(None);
        }
        Ok(Some(Credentials::load(&default)?))
    }

    pub async fn client(&self) -> anyhow::Result<Client> {
        let credentials = self.credentials()?;
        let endpoints = match (&credentials, self.connect.is_empty()) {
            (_, false) => self.connect.clone(),
            (Some(c), true) => c.info.endpoints.clone(),
            (None, true) => anyhow::bail!(
                "no credentials: pass --credentials DIR (an operator bundle), --data DIR (the coordinator's data folder, whose credentials/admin `serve` writes), or --connect tcp/HOST:PORT for a coordinator without link security"
            ),
        };
        Ok(Client::connect(&endpoints, Duration::from_secs(self.timeout_s.clamp(1, 600)), credentials.as_ref()).await?)
    }
}

#[derive(Subcommand, Debug)]
pub enum JobCmd {
    /// Queue a restocking job.
    Submit {
        /// The store (one with a layout: `coordinator layout list`).
        #[arg(long)]
        store: String,
        /// The program to run there (`coordinator program list`).
        #[arg(long)]
        program: String,
        /// Program version (default: the newest).
        #[arg(long)]
        version: Option<u32>,
        /// The aisle of the shelf to restock.
        #[arg(long, default_value_t = 1)]
        aisle: u16,
        /// Its bay.
        #[arg(long, default_value_t = 1)]
        bay: u16,
        /// The board (its size comes from the store's layout).
        #[arg(long, default_value_t = 1)]
        board: u8,
        /// Place this many items (default: fill every empty slot).
        #[arg(long)]
        items: Option<u16>,
        /// 0 (lowest) to 9.
        #[arg(long, default_value_t = 5)]
        priority: u8,
        /// Do not start before this many seconds from now.
        #[arg(long)]
        start_in_s: Option<u64>,
        /// Finish within this many seconds from now (orders the queue).
        #[arg(long)]
        deadline_in_s: Option<u64>,
    },
    /// List jobs.
    List {
        /// Only jobs in this state (queued, assigned, running, completed, failed, cancelled).
        #[arg(long)]
        state: Option<String>,
        /// Only jobs of this store.
        #[arg(long)]
        store: Option<String>,
    },
    /// One job with its history.
    Show {
        /// The job's id (e.g. job-000012).
        id: String,
    },
    /// Cancel a queued or running job (the robot stops after its current item).
    Cancel {
        /// The job's id.
        id: String,
    },
    /// Run a failed or cancelled job again (a new job, same program version).
    Retry {
        /// The failed or cancelled job's id.
        id: String,
    },
}

#[derive(Subcommand, Debug)]
pub enum RobotCmd {
    /// Pause a robot: it finishes its current item and takes no work.
    Pause {
        /// The robot's id.
        id: String,
    },
    /// Resume a paused robot.
    Resume {
        /// The robot's id.
        id: String,
    },
    /// Issue a robot's link credentials: writes a bundle (certificate, key,
    /// the fleet CA, the endpoint) for `robot-agent run --credentials DIR`.
    Enroll {
        /// The robot's id.
        id: String,
        /// The store it works in.
        #[arg(long)]
        store: String,
        /// Where to write the bundle (default: ./credentials/ID).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Move the robot here from another store: its credential there is
        /// revoked first (a robot id is enrolled in one store only).
        #[arg(long)]
        replace: bool,
    },
    /// Cut a robot off the fleet link, for good (within seconds, without a
    /// restart of the coordinator or the other robots).
    Revoke {
        /// The robot's id.
        id: String,
    },
}

#[derive(Subcommand, Debug)]
pub enum ProgramCmd {
    /// The newest version of every program, or those of one shelf.
    List {
        /// Only programs for this product (substring, case-insensitive).
        #[arg(long)]
        product: Option<String>,
        /// Only programs run at this shelf location: STORE/AISLE/BAY/BOARD.
        #[arg(long)]
        shelf: Option<String>,
    },
    /// One program (newest version, or --version), with all its versions.
    Show {
        /// The program's id.
        id: String,
        /// This version (default: the newest).
        #[arg(long)]
        version: Option<u32>,
    },
    /// Write programs (every version) to a bundle file.
    Export {
        /// Program ids (default: all).
        ids: Vec<String>,
        /// The bundle file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Store the programs of a bundle file: all or nothing.
    Import {
        /// The bundle file (from `program export`).
        file: PathBuf,
    },
}

fn seconds_from_now(s: u64) -> u64 {
    protocol::now_ms().saturating_add(s.saturating_mul(1000))
}

pub fn age(at_ms: u64) -> String {
    let s = protocol::now_ms().saturating_sub(at_ms) / 1000;
    match s {
        0..=59 => format!("{s}s ago"),
        60..=3599 => format!("{}m ago", s / 60),
        _ => format!("{}h ago", s / 3600),
    }
}

pub async fn job(conn: Connection, command: JobCmd) -> anyhow::Result<()> {
    let client = conn.client().await?;
    match command {
        JobCmd::Submit { store, program, version, aisle, bay, board, items, priority, start_in_s, deadline_in_s } => {
            let spec = JobSpec {
                store: StoreId::new(store).context("--store")?,
                // The coordinator takes the board's size from the layout.
                shelf: ShelfLocation { aisle, bay, board, geometry: ShelfGeometry::default() },
                program: ProgramId::new(program).context("--program")?,
                program_version: version,
                quantity: items.map_or(Quantity::Fill, Quantity::Items),
                priority,
                not_before_ms: start_in_s.map(seconds_from_now),
                deadline_ms: deadline_in_s.map(seconds_from_now),
            };
            protocol::Validate::validate(&spec)?;
            let id = client.submit(spec).await?;
            if conn.json {
                println!("{}", serde_json::json!({ "job": id }));
            } else {
                println!("queued {id}");
            }
        }
        JobCmd::List { state, store } => {
            let filter = protocol::JobQuery {
                state: state.as_deref().map(protocol::JobStateKind::parse).transpose().map_err(anyhow::Error::msg)?,
                store: store.map(protocol::StoreId::new).transpose().context("--store")?,
                ..protocol::JobQuery::default()
            };
            let jobs = client.jobs(filter).await?;
            if conn.json {
                println!("{}", serde_json::to_string(&jobs)?);
            } else {
                println!("{:<12} {:<10} {:<22} {:<10} {:>3} {:<12} {:>9} {:>10}", "JOB", "STORE", "PROGRAM", "STATE", "PRI", "ROBOT", "PLACED", "CREATED");
                for r in &jobs {
                    println!(
                        "{:<12} {:<10} {:<22} {:<10} {:>3} {:<12} {:>9} {:>10}",
                        r.job.id.as_str(),
                        r.job.store.as_str(),
                        r.job.program.to_string(),
                        r.state.name(),
                        r.job.priority,
                        r.state.robot().map(|x| x.to_string()).unwrap_or_else(|| "-".into()),
                        format!("{}/{}", r.progress.placed, r.progress.total),
                        age(r.job.created_ms)
                    );
                }
                println!("{} job(s)", jobs.len());
            }
        }
        JobCmd::Show { id } => {
            let record = client.job(JobId::new(id).context("job id")?).await?;
            if conn.json {
                println!("{}", serde_json::to_string(&record)?);
            } else {
                let j = &record.job;
                println!("{}  {}  store {}  {}  priority {}", j.id, record.state.name(), j.store, j.shelf, j.priority);
                println!(
                    "program {}  quantity {}  placed {}/{}  attempt {}",
                    j.program, j.quantity, record.progress.placed, record.progress.total, record.attempt
                );
                if let Some(why) = &record.waiting {
                    println!("not assigned: {why}");
                }
                if let Some(cause) = &record.cause {
                    println!("  {:>10}  {cause}", age(record.history.first().map_or(j.created_ms, |t| t.at_ms)));
                }
                for t in &record.history {
                    println!("  {:>10}  {}", age(t.at_ms), t.state);
                }
                if let Some(verified) = record.outcome.verified {
                    println!("verified by the final look: {verified} of {} placed", record.progress.placed);
                }
                for s in &record.outcome.skipped {
                    println!("skipped row {}, column {}, stack {}: {}", s.slot.row, s.slot.column, s.slot.stack, s.reason);
                }
            }
        }
        JobCmd::Retry { id } => {
            let new = client.retry(JobId::new(id.clone()).context("job id")?).await?;
            if conn.json {
                println!("{}", serde_json::json!({ "retried": id, "job": new }));
            } else {
                println!("queued {new} (a retry of {id})");
            }
        }
        JobCmd::Cancel { id } => {
            client.cancel(JobId::new(id.clone()).context("job id")?).await?;
            if conn.json {
                println!("{}", serde_json::json!({ "cancelled": id }));
            } else {
                println!("cancelled {id}");
            }
        }
    }
    client.close().await;
    Ok(())
}

pub async fn robots(conn: Connection) -> anyhow::Result<()> {
    let client = conn.client().await?;
    let robots = client.robots().await?;
    if conn.json {
        println!("{}", serde_json::to_string(&robots)?);
    } else {
        println!("{:<12} {:<10} {:<9} {:>7} {:<16} {:>9} {:>10}", "ROBOT", "STORE", "STATUS", "BATTERY", "JOB", "PLACED", "SEEN");
        for r in &robots {
            println!(
                "{:<12} {:<10} {:<9} {:>6.0}% {:<16} {:>9} {:>10}",
                r.robot.as_str(),
                r.store.as_str(),
                r.status.name(),
                r.battery * 100.0,
                r.current_job.as_ref().map(|(j, a)| format!("{j}#{a}")).unwrap_or_else(|| "-".into()),
                format!("{}/{}", r.progress.placed, r.progress.total),
                age(r.at_ms)
            );
        }
        println!("{} robot(s)", robots.len());
    }
    client.close().await;
    Ok(())
}

pub async fn sites(conn: Connection) -> anyhow::Result<()> {
    let client = conn.client().await?;
    let sites = client.sites().await?;
    if conn.json {
        println!("{}", serde_json::to_string(&sites)?);
    } else {
        println!("{:<16} {:>7} {:>7} {:>10} {:>12} {:>13}", "STORE", "ROBOTS", "ONLINE", "OPEN JOBS", "LOW SHELVES", "LAST CONTACT");
        for s in &sites {
            let contact = s.last_contact_ms.map(age).unwrap_or_else(|| "never".into());
            println!("{:<16} {:>7} {:>7} {:>10} {:>12} {:>13}", s.store.as_str(), s.robots, s.robots_online, s.open_jobs, s.low_shelves, contact);
        }
        println!("{} store(s)", sites.len());
    }
    client.close().await;
    Ok(())
}

pub async fn chain(conn: Connection) -> anyhow::Result<()> {
    let client = conn.client().await?;
    let chain = client.chain().await?;
    if conn.json {
        println!("{}", serde_json::to_string(&chain)?);
    } else {
        let linked = if chain.linked { "linked" } else { "not linked to a chain" };
        println!(
            "site {} ({linked}): {} version(s), {} adopted, fingerprint {}",
            chain.site.as_str(),
            chain.library_versions,
            chain.adopted,
            &chain.fingerprint[..12]
        );
        println!("{:<16} {:>13} {:>9} {:>8}  STORES", "SITE", "LAST HEARD", "VERSIONS", "IN STEP");
        for p in &chain.peers {
            let stores: Vec<&str> = p.summaries.iter().map(|s| s.store.as_str()).collect();
            let in_step = if p.in_step { "yes" } else { "no" };
            println!("{:<16} {:>13} {:>9} {:>8}  {}", p.site.as_str(), age(p.heard_ms), p.library_versions, in_step, stores.join(", "));
        }
        for c in &chain.conflicts {
            let origins: Vec<&str> = c.origins.iter().map(|s| s.as_str()).collect();
            println!(
                "conflict: {} v{} made at {} (running here: {}'s); settle it with a new version",
                c.program.as_str(),
                c.version,
                origins.join(" and "),
                c.running.as_str()
            );
        }
        println!("{} other site(s), {} conflict(s)", chain.peers.len(), chain.conflicts.len());
    }
    client.close().await;
    Ok(())
}

pub async fn robot(conn: Connection, command: RobotCmd) -> anyhow::Result<()> {
    let (id, pause) = match command {
        RobotCmd::Pause { id } => (id, true),
        RobotCmd::Resume { id } => (id, false),
        RobotCmd::Enroll { id, store, out, replace } => return crate::access::enroll(conn, id, store, out, replace).await,
        RobotCmd::Revoke { id } => return crate::access::revoke(conn, id).await,
    };
    let client = conn.client().await?;
    client.pause(RobotId::new(id.clone()).context("robot id")?, pause).await?;
    let done = if pause { "paused" } else { "resumed" };
    if conn.json {
        println!("{}", serde_json::json!({ done: id }));
    } else {
        println!("{done} {id}");
    }
    client.close().await;
    Ok(())
}

pub async fn program(conn: Connection, command: ProgramCmd) -> anyhow::Result<()> {
    // A bundle is read and checked before anything is sent.
    let bundle = match &command {
        ProgramCmd::Import { file } => {
            let text = std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
            Some(ProgramBundle::from_json(&text).with_context(|| file.display().to_string())?)
        }
        _ => None,
    };
    let client = conn.client().await?;
    match command {
        ProgramCmd::List { product, shelf } => list_programs(&client, conn.json, product, shelf).await?,
        ProgramCmd::Show { id, version } => show_program(&client, conn.json, id, version).await?,
        ProgramCmd::Export { ids, out } => {
            let ids: Vec<ProgramId> = if ids.is_empty() {
                client.programs().await?.into_iter().map(|p| p.id).collect()
            } else {
                ids.into_iter().map(|i| ProgramId::new(i).context("program id")).collect::<anyhow::Result<_>>()?
            };
            let mut programs = Vec::new();
            for id in ids {
                programs.extend(client.program_versions(id).await?);
            }
            let count = programs.len();
            std::fs::write(&out, ProgramBundle::new(programs).to_json()).with_context(|| format!("writing {}", out.display()))?;
            if conn.json {
                println!("{}", serde_json::json!({ "exported": count, "file": out }));
            } else {
                println!("exported {count} program version(s) to {}", out.display());
            }
        }
        ProgramCmd::Import { .. } => {
            let bundle = bundle.expect("read above");
            let protocol::messages::coordinator_to_client::ImportCounts { stored, unchanged } = client.import(bundle.programs).await?;
            if conn.json {
                println!("{}", serde_json::json!({ "stored": stored, "unchanged": unchanged }));
            } else {
                println!("imported {stored} new program version(s), {unchanged} already present");
            }
        }
    }
    client.close().await;
    Ok(())
}

/// `program list`: every program, or those of a product or a shelf.
async fn list_programs(client: &Client, json: bool, product: Option<String>, shelf: Option<String>) -> anyhow::Result<()> {
    let wanted = product.map(|p| p.to_lowercase());
    let all = match shelf {
        Some(shelf) => {
            let protocol::ShelfId { store, aisle, bay, board } = crate::shelves::parse_location(&shelf).context("--shelf")?;
            client.programs_at_shelf(store, aisle, bay, board).await?
        }
        None => client.programs().await?,
    };
    let list: Vec<_> = all.into_iter().filter(|p| wanted.as_ref().is_none_or(|w| p.product.to_lowercase().contains(w))).collect();
    if json {
        println!("{}", serde_json::to_string(&list)?);
        return Ok(());
    }
    println!("{:<20} {:>7} {:<16} GOAL", "PROGRAM", "VERSION", "PRODUCT");
    for p in &list {
        println!("{:<20} {:>7} {:<16} {}", p.id.as_str(), p.latest_version, p.product, p.goal);
    }
    println!("{} program(s)", list.len());
    Ok(())
}

/// `program show`: one version, its actions and every version's provenance.
async fn show_program(client: &Client, json: bool, id: String, version: Option<u32>) -> anyhow::Result<()> {
    let id = ProgramId::new(id).context("program id")?;
    let program = client.program(id.clone(), version).await?;
    let versions = client.program_versions(id).await?;
    let reach = client.reach(program.reference()).await?;
    if json {
        println!("{}", serde_json::json!({ "program": program, "reach": reach }));
        return Ok(());
    }
    let p = &program.product;
    println!("{}  {} ({}, {:.3} × {:.3} × {:.3} m)", program.reference(), p.name, p.shape, p.width_m, p.depth_m, p.height_m);
    println!("goal: {}", program.goal);
    for a in &program.actions {
        let source = reach
            .as_ref()
            .and_then(|r| r.actions.iter().find(|o| o.name == a.name))
            .map_or_else(|| "imported or uploaded".to_string(), |o| o.source.to_string());
        println!("action \"{}\": {} poses, from the {source}", a.name, a.steps.len());
    }
    match &reach {
        None => println!("reach: not checked on a robot (uploaded or imported)"),
        Some(r) => {
            let s = &r.shelf;
            println!("reach: {} on a {:.2} × {:.2} × {:.2} m shelf", r.summary(), s.width_m, s.depth_m, s.clearance_m);
            for u in &r.unreached {
                println!("  unreached: row {}, column {}, stack {} ({:.2}, {:.2} m): {}", u.row, u.column, u.stack, u.x_m, u.y_m, u.reason);
            }
        }
    }
    println!("versions:");
    for v in &versions {
        let p = &v.provenance;
        let revises = p.parent_version.map(|x| format!(", revises v{x}")).unwrap_or_default();
        println!("  v{:<3} taught by {} in {} {}{revises}", v.version, p.robot, p.store, age(p.taught_at_ms));
    }
    Ok(())
}

pub async fn priors(conn: Connection, top: usize) -> anyhow::Result<()> {
    let client = conn.client().await?;
    let prior = client.prior().await?;
    anyhow::ensure!(prior.space == FLEET_SPACE, "prior over unknown space {:?}", prior.space);
    let space = HypothesisSpace::new(true);
    anyhow::ensure!(prior.probabilities.len() == space.len(), "prior has {} entries, expected {}", prior.probabilities.len(), space.len());
    let mut ranked: Vec<(usize, f64)> = prior.probabilities.iter().copied().enumerate().collect();
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    if conn.json {
        let list: Vec<_> = ranked.iter().take(top).map(|&(i, p)| serde_json::json!({ "arrangement": space.get(i), "probability": p })).collect();
        println!("{}", serde_json::json!({ "revision": prior.revision, "programs_learned": prior.programs_learned, "top": list }));
    } else {
        println!("fleet prior revision {}, learned from {} confirmed program(s) on top of Table I", prior.revision, prior.programs_learned);
        println!("{:>4} {:>8}  ARRANGEMENT (rows, columns, stacks, row gap, column gap, layout)", "RANK", "P");
        for (rank, &(i, p)) in ranked.iter().take(top).enumerate() {
            let h = space.get(i);
            use protocol::teach::or_none;
            println!(
                "{:>4} {:>7.2}%  {}, {}, {}, {}, {}, {}",
                rank + 1,
                p * 100.0,
                h.rows,
                h.columns,
                h.stacks,
                or_none(h.row_gap),
                or_none(h.column_gap),
                or_none(h.layout)
            );
        }
    }
    client.close().await;
    Ok(())
}
