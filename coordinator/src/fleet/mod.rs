//! The coordinator's decisions, free of I/O: job intake, assignment, progress,
//! retries, cancellation, robots coming and going, restart reconciliation.
//!
//! [`Fleet`] owns the in-memory view, writes every job change through to the
//! [`Store`] before acknowledging it, and returns the commands to send as
//! [`Outbound`] values; the server performs the sending. Keeping it free of
//! Zenoh makes each rule testable on its own.
//!
//! One concern per file: [`requests`] routes API requests; [`jobs`] is a
//! job's life (intake, cancel, re-queue, reports); [`dispatch`] matches
//! jobs with robots; [`robots`] follows robots; [`restart`] is housekeeping
//! and restart reconciliation; [`library`] the program library and
//! imports; [`layouts`] the stores' aisles, bays and boards, which jobs
//! are checked against; [`shelves`] the shelf locations' records; [`teach`] stores
//! goals taught on the dashboard; [`history`] shelves' fill over time and
//! the charts' sampled series; [`prior`] the
//! learned prior; [`feed`] the live feed's diff; [`metrics`] the counters;
//! [`site`] what a store's own coordinator refuses.

mod chain;
#[cfg(test)]
mod chain_tests;
mod dispatch;
mod feed;
mod history;
#[cfg(test)]
mod history_tests;
mod index;
mod jobs;
#[cfg(test)]
mod layout_tests;
mod layouts;
mod library;
mod metrics;
mod prior;
mod requests;
mod restart;
mod robots;
#[cfg(test)]
mod rules_tests;
#[cfg(test)]
mod shelf_tests;
mod shelves;
mod site;
mod teach;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::sync::Arc;

use goal_inference::prior::{PriorParams, FLEET_SPACE};
use goal_inference::{HypothesisSpace, Prior};
use protocol::messages::coordinator_to_client::{ErrorKind, FleetPrior, Reply};
use protocol::messages::coordinator_to_robot::Command;
use protocol::{JobId, JobRecord, JobState, ProgramRef, RobotId, RobotState, StoreId, TimestampMs};
use skill_store::{Storage, StorageError};

pub use chain::{ChainMerge, ChainWants};
use feed::Changes;
pub use feed::FleetChanges;
pub use metrics::{FleetGauges, HttpLabels, LoopLabels, Metrics};
pub use requests::backup_store;
use robots::RobotEntry;

/// A command for one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Outbound {
    pub store: StoreId,
    pub robot: RobotId,
    pub command: Command,
}

/// Rules the fleet runs by.
#[derive(Debug, Clone)]
pub struct FleetRules {
    pub max_attempts: u32,
    pub assign_timeout_ms: u64,
    pub restart_grace_ms: u64,
    /// A job taken back from its robot waits this long before another robot
    /// gets it: the first may still be acting on its last confirmation.
    pub holder_lease_ms: u64,
    /// α of the learned prior: how many confirmed programs Table I is worth.
    pub prior_strength: f64,
    /// Most robots the registry holds; a new robot beyond it is refused.
    pub max_robots: usize,
    /// Most robots working in one aisle of a store at once.
    pub robots_per_aisle: usize,
    /// Charge a robot must still hold after a job (and the drive back to
    /// the dock), 0 to 1.
    pub battery_reserve: f32,
    /// An idle robot below this charge is sent to the dock.
    pub charge_below: f32,
    /// What driving and items cost (the agents drain by the same model).
    pub energy: protocol::EnergyModel,
    /// An audit that finds a shelf filled below this ratio queues a fill
    /// job; per store where `restock_below_by_store` names it.
    pub restock_below: f32,
    pub restock_below_by_store: BTreeMap<String, f32>,
    /// Per store: audit every known shelf every this many minutes.
    pub audit_every_min_by_store: BTreeMap<String, u64>,
    /// The program library's bounds.
    pub library_max_programs: usize,
    pub library_max_versions: u32,
    pub library_max_bundle_bytes: usize,
    /// The charts' sampling period and length.
    pub history_interval_ms: u64,
    pub history_samples: usize,
    /// The one store served (a store's own coordinator); `None`: all.
    pub site: Option<StoreId>,
    /// This site's name in the chain.
    pub chain_site: StoreId,
}

impl FleetRules {
    /// The defaults of [`crate::CoordinatorConfig`].
    pub fn from_config(config: &crate::CoordinatorConfig) -> Self {
        FleetRules {
            max_attempts: config.max_attempts,
            assign_timeout_ms: config.assign_timeout_ms,
            restart_grace_ms: config.restart_grace_ms,
            holder_lease_ms: config.holder_lease_ms,
            prior_strength: config.prior_strength,
            max_robots: config.max_robots,
            robots_per_aisle: config.robots_per_aisle,
            battery_reserve: config.battery_reserve,
            charge_below: config.charge_below,
            energy: config.energy,
            restock_below: config.restock_below,
            restock_below_by_store: config.restock_below_by_store.clone(),
            audit_every_min_by_store: config.audit_every_min_by_store.clone(),
            library_max_programs: config.library_max_programs,
            library_max_versions: config.library_max_versions,
            library_max_bundle_bytes: config.library_max_bundle_bytes,
            history_interval_ms: config.history_interval_ms,
            history_samples: config.history_samples,
            site: config.site.as_ref().and_then(|s| StoreId::new(s.clone()).ok()),
            chain_site: config.chain_site(),
        }
    }

    /// The store's `restock_below`.
    pub fn restock_below_in(&self, store: &StoreId) -> f32 {
        self.restock_below_by_store.get(store.as_str()).copied().unwrap_or(self.restock_below)
    }
}

pub struct Fleet {
    storage: Arc<dyn Storage>,
    rules: FleetRules,
    metrics: Arc<Metrics>,
    robots: BTreeMap<RobotId, RobotEntry>,
    jobs: BTreeMap<JobId, JobRecord>,
    /// Every shelf location jobs have restocked, in location order.
    shelves: BTreeMap<protocol::ShelfId, protocol::ShelfRecord>,
    /// Per shelf, the open job that made or re-programmed its record and
    /// the record before (none for a new shelf): a cancelled job that
    /// never saw the shelf leaves it as it was.
    shelf_before_job: BTreeMap<protocol::ShelfId, (JobId, Option<protocol::ShelfRecord>)>,
    /// Each store's aisles, bays and boards: jobs are checked against them.
    layouts: BTreeMap<StoreId, protocol::StoreLayout>,
    /// The jobs' ids by state (kept by `save`).
    index: index::JobIndex,
    started_ms: TimestampMs,
    /// Jobs in flight when the store was loaded, awaiting reconciliation.
    in_flight_at_load: Vec<(JobId, u32)>,
    reconciled: bool,
    space: HypothesisSpace,
    table_i: Prior,
    prior: FleetPrior,
    /// Set when the prior changed and agents have not been told yet.
    prior_changed: bool,
    requirements: std::collections::HashMap<ProgramRef, (protocol::Product, Vec<protocol::Primitive>)>,
    /// What changed since [`Fleet::take_changes`] was last called.
    changes: Changes,
    /// When each scheduled store was last audited (from start: the first
    /// audit comes one period after the coordinator starts).
    audited_at: BTreeMap<String, TimestampMs>,
    /// Where each scheduled store's next page of shelves to audit starts.
    audit_offset: BTreeMap<String, u32>,
    /// The dashboard's charts, sampled in [`Fleet::tick`].
    charts: history::Charts,
    /// On a secured link, the robots with a valid credential: anything from
    /// another robot is refused. `None`: a plain link admits every robot.
    admitted: Option<BTreeMap<RobotId, StoreId>>,
    /// What this site shares with, and knows of, the chain's other sites.
    chain: chain::ChainState,
}

pub(crate) fn error(kind: ErrorKind, message: impl Into<String>) -> Reply {
    Reply::Error { kind, message: message.into() }
}

pub(crate) fn store_error(e: StorageError) -> Reply {
    match e {
        StorageError::VersionExists { .. } | StorageError::VersionGap { .. } => error(ErrorKind::Conflict, e.to_string()),
        StorageError::Invalid(_) => error(ErrorKind::BadRequest, e.to_string()),
        other => {
            tracing::error!(error = %other, "store failure");
            error(ErrorKind::Internal, other.to_string())
        }
    }
}

impl Fleet {
    /// The fleet's sizes for the metrics scrape: jobs by state, robots by
    /// status (offline when their link is gone), the queue's depth.
    pub fn gauges(&self) -> FleetGauges {
        let jobs: BTreeMap<&'static str, u64> = self.index.counts().map(|(k, n)| (k.as_str(), n as u64)).collect();
        let mut robots: BTreeMap<&'static str, u64> = BTreeMap::new();
        for entry in self.robots.values() {
            let status = if entry.online { entry.state.status } else { protocol::RobotStatus::Offline };
            *robots.entry(status.name()).or_insert(0) += 1;
        }
        let queue_depth = self.index.count(protocol::JobStateKind::Queued) as u64;
        let mut to_restock: BTreeMap<String, u64> = self.layouts.keys().map(|s| (s.to_string(), 0)).collect();
        for shelf in self.shelves.values().filter(|s| self.attention(s).urgency == protocol::Urgency::Restock) {
            *to_restock.entry(shelf.id.store.to_string()).or_insert(0) += 1;
        }
        FleetGauges {
            jobs_by_state: jobs.into_iter().collect(),
            robots_by_status: robots.into_iter().collect(),
            queue_depth,
            shelves_to_restock: to_restock.into_iter().collect(),
        }
    }

    /// The store the fleet writes through (for work done beside the loop).
    pub fn storage(&self) -> Arc<dyn Storage> {
        self.storage.clone()
    }

    /// Loads jobs and robots from the store. Robots start offline until
    /// their liveliness token is seen; in-flight jobs wait for
    /// [`Fleet::reconcile`] after the grace period.
    pub fn load(storage: Arc<dyn Storage>, rules: FleetRules, metrics: Arc<Metrics>, now: TimestampMs) -> Result<Self, StorageError> {
        let jobs: BTreeMap<JobId, JobRecord> = storage.jobs()?.into_iter().map(|r| (r.job.id.clone(), r)).collect();
        let mut index = index::JobIndex::default();
        for record in jobs.values() {
            index.moved(&record.job.id, None, record.state.kind());
        }
        let robots = storage
            .robots()?
            .into_iter()
            .map(|state| {
                let entry = RobotEntry::offline(state);
                (entry.state.robot.clone(), entry)
            })
            .collect();
        let space = HypothesisSpace::new(true);
        let table_i = Prior::table_i(&space, PriorParams::default());
        let prior = FleetPrior { revision: 0, space: FLEET_SPACE.into(), probabilities: table_i.probabilities().to_vec(), programs_learned: 0 };
        let charts = history::Charts::new(rules.history_samples);
        let chain = chain::ChainState::new(rules.chain_site.clone());
        let mut fleet = Fleet {
            storage,
            rules,
            metrics,
            robots,
            jobs,
            shelves: BTreeMap::new(),
            layouts: BTreeMap::new(),
            shelf_before_job: BTreeMap::new(),
            audited_at: BTreeMap::new(),
            audit_offset: BTreeMap::new(),
            index,
            started_ms: now,
            in_flight_at_load: Vec::new(),
            reconciled: false,
            space,
            table_i,
            prior,
            prior_changed: false,
            requirements: Default::default(),
            changes: Changes::default(),
            charts,
            admitted: None,
            chain,
        };
        fleet.load_chain()?;
        fleet.relearn_prior()?;
        fleet.load_layouts()?;
        fleet.load_shelves()?;
        // Robots keep holding their in-flight jobs until reconciliation.
        let held: Vec<(RobotId, JobId, u32)> = fleet
            .jobs
            .values()
            .filter_map(|r| match &r.state {
                JobState::Assigned { robot, attempt } | JobState::Running { robot, attempt } => Some((robot.clone(), r.job.id.clone(), *attempt)),
                _ => None,
            })
            .collect();
        for (robot, job, attempt) in held {
            if let Some(entry) = fleet.robots.get_mut(&robot) {
                entry.holding = Some((job.clone(), attempt, now));
            }
            fleet.in_flight_at_load.push((job, attempt));
        }
        Ok(fleet)
    }

    pub fn metrics(&self) -> &Arc<Metrics> {
        &self.metrics
    }

    pub fn job(&self, id: &JobId) -> Option<&JobRecord> {
        self.jobs.get(id)
    }

    pub fn jobs(&self) -> impl Iterator<Item = &JobRecord> {
        self.jobs.values()
    }

    /// Robot states as last known (offline ones included).
    pub fn robot_states(&self) -> Vec<RobotState> {
        self.robots.values().map(|e| e.state.clone()).collect()
    }

    /// Writes a job change through to the store (its shelf first, so the
    /// job's flush makes both durable), then to memory.
    fn save(&mut self, record: JobRecord) -> Result<(), StorageError> {
        let old = self.jobs.get(&record.job.id).map(|r| r.state.kind());
        self.track_shelf(old, &record);
        self.storage.put_job(&record)?;
        self.changes.jobs.insert(record.job.id.clone());
        self.index.moved(&record.job.id, old, record.state.kind());
        self.jobs.insert(record.job.id.clone(), record);
        Ok(())
    }
}
