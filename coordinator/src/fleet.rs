//! The coordinator's decisions, free of I/O: job intake, assignment, progress,
//! retries, cancellation, robots coming and going, restart reconciliation.
//!
//! [`Fleet`] owns the in-memory view, writes every job change through to the
//! [`Store`] before acknowledging it, and returns the commands to send as
//! [`Outbound`] values; the server performs the sending. Keeping it free of
//! Zenoh makes each rule testable on its own.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, FleetPrior, ProgramSummary, Reply};
use protocol::ShelfProgram;
use robot_agent::inference::prior::{PriorParams, FLEET_SPACE};
use robot_agent::inference::{HypothesisSpace, Prior};
use protocol::messages::coordinator_to_robot::Command;
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport};
use protocol::{JobId, JobRecord, JobSpec, JobState, Progress, ProgramRef, Quantity, RestockJob, RobotId, RobotState, RobotStatus, StoreId, TimestampMs};
use skill_store::{Store, StoreError};

/// Counters an operator (and the tests) can read.
#[derive(Debug, Default)]
pub struct Metrics {
    /// Messages on robot keys that failed to decode or validate, or whose
    /// payload disagreed with the key they came on.
    pub rejected_messages: AtomicU64,
    /// Requests to the API that were malformed.
    pub rejected_requests: AtomicU64,
    /// Reports from an old attempt, a finished job or an unknown job.
    pub stale_reports: AtomicU64,
    pub jobs_assigned: AtomicU64,
    pub jobs_requeued: AtomicU64,
    pub state_messages: AtomicU64,
}

impl Metrics {
    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }
}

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
    /// α of the learned prior: how many confirmed programs Table I is worth.
    pub prior_strength: f64,
}

struct RobotEntry {
    state: RobotState,
    online: bool,
    /// Set once a state message arrived since the robot came online.
    reported: bool,
    paused_by_operator: bool,
    /// The job and attempt this robot holds, and since when.
    holding: Option<(JobId, u32, TimestampMs)>,
    /// The battery level last sent to the live feed.
    shown_battery: f32,
}

/// Ids of what changed, for the live event stream.
#[derive(Default)]
struct Changes {
    jobs: BTreeSet<JobId>,
    robots: BTreeSet<RobotId>,
    programs: bool,
}

/// What changed since the last call of [`Fleet::take_changes`].
#[derive(Debug, Default)]
pub struct FleetChanges {
    pub jobs: Vec<JobRecord>,
    pub robots: Vec<RobotState>,
    /// A program version was stored (the library and prior changed).
    pub programs: bool,
}

impl FleetChanges {
    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty() && self.robots.is_empty() && !self.programs
    }
}

pub struct Fleet {
    store: Arc<dyn Store>,
    rules: FleetRules,
    metrics: Arc<Metrics>,
    robots: BTreeMap<RobotId, RobotEntry>,
    jobs: BTreeMap<JobId, JobRecord>,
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
}

fn error(kind: ErrorKind, message: impl Into<String>) -> Reply {
    Reply::Error { kind, message: message.into() }
}

fn store_error(e: StoreError) -> Reply {
    match e {
        StoreError::VersionExists { .. } | StoreError::VersionGap { .. } => error(ErrorKind::Conflict, e.to_string()),
        StoreError::Invalid(_) => error(ErrorKind::BadRequest, e.to_string()),
        other => {
            tracing::error!(error = %other, "store failure");
            error(ErrorKind::Internal, other.to_string())
        }
    }
}

impl Fleet {
    /// Loads jobs and robots from the store. Robots start offline until
    /// their liveliness token is seen; in-flight jobs wait for
    /// [`Fleet::reconcile`] after the grace period.
    pub fn load(store: Arc<dyn Store>, rules: FleetRules, metrics: Arc<Metrics>, now: TimestampMs) -> Result<Self, StoreError> {
        let jobs = store.jobs()?.into_iter().map(|r| (r.job.id.clone(), r)).collect();
        let robots = store
            .robots()?
            .into_iter()
            .map(|mut state| {
                state.status = RobotStatus::Offline;
                let entry = RobotEntry { state, online: false, reported: false, paused_by_operator: false, holding: None, shown_battery: -1.0 };
                (entry.state.robot.clone(), entry)
            })
            .collect();
        let space = HypothesisSpace::new(true);
        let table_i = Prior::table_i(&space, PriorParams::default());
        let prior = FleetPrior { revision: 0, space: FLEET_SPACE.into(), probabilities: table_i.probabilities().to_vec(), programs_learned: 0 };
        let mut fleet = Fleet {
            store,
            rules,
            metrics,
            robots,
            jobs,
            started_ms: now,
            in_flight_at_load: Vec::new(),
            reconciled: false,
            space,
            table_i,
            prior,
            prior_changed: false,
            requirements: Default::default(),
            changes: Changes::default(),
        };
        fleet.relearn_prior()?;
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

    /// Recomputes the fleet prior from the newest version of every stored
    /// program (each program counts once): see [`Prior::learned`].
    fn relearn_prior(&mut self) -> Result<(), StoreError> {
        // Called whenever a program version was stored.
        self.changes.programs = true;
        let mut counts = vec![0u32; self.space.len()];
        let mut learned = 0u32;
        for program in self.store.latest_programs()? {
            if let Some(i) = self.space.classify(&program.goal) {
                counts[i] += 1;
                learned += 1;
            }
        }
        let prior = Prior::learned(&self.table_i, &counts, self.rules.prior_strength).unwrap_or_else(|| self.table_i.clone());
        if learned != self.prior.programs_learned || self.prior.revision == 0 {
            self.prior = FleetPrior {
                revision: self.prior.revision + 1,
                space: FLEET_SPACE.into(),
                probabilities: prior.probabilities().to_vec(),
                programs_learned: learned,
            };
            self.prior_changed = true;
        }
        Ok(())
    }

    /// The current fleet prior.
    pub fn prior(&self) -> &FleetPrior {
        &self.prior
    }

    /// The prior, once after each change, for publishing to the agents.
    pub fn take_prior_update(&mut self) -> Option<FleetPrior> {
        std::mem::take(&mut self.prior_changed).then(|| self.prior.clone())
    }

    /// The programs of the jobs run at one shelf location, newest first.
    fn programs_at_shelf(&self, store: &StoreId, aisle: u16, bay: u16, board: u8) -> Reply {
        let mut here: Vec<&JobRecord> = self
            .jobs
            .values()
            .filter(|r| &r.job.store == store && (r.job.shelf.aisle, r.job.shelf.bay, r.job.shelf.board) == (aisle, bay, board))
            .collect();
        here.sort_by_key(|r| std::cmp::Reverse((r.job.created_ms, r.job.id.clone())));
        let mut seen = std::collections::BTreeSet::new();
        let mut list = Vec::new();
        for record in here {
            let program = &record.job.program;
            if !seen.insert(program.id.clone()) {
                continue;
            }
            match self.store.program(&program.id, program.version) {
                Ok(Some(p)) => list.push(ProgramSummary { id: p.id, latest_version: p.version, product: p.product.name, goal: p.goal }),
                Ok(None) => {}
                Err(e) => return store_error(e),
            }
        }
        Reply::Programs(list)
    }

    /// Stores a bundle of programs, all or nothing.
    fn import(&mut self, mut programs: Vec<ShelfProgram>) -> Reply {
        programs.sort_by(|a, b| (&a.id, a.version).cmp(&(&b.id, b.version)));
        let mut fresh: Vec<&ShelfProgram> = Vec::new();
        let mut unchanged = 0u32;
        let mut next: BTreeMap<protocol::ProgramId, u32> = BTreeMap::new();
        for program in &programs {
            let existing = match self.store.program(&program.id, program.version) {
                Ok(found) => found,
                Err(e) => return store_error(e),
            };
            match existing {
                Some(stored) if stored == *program => unchanged += 1,
                Some(_) => {
                    return error(ErrorKind::Conflict, format!("{} differs from the stored version; nothing imported", program.reference()));
                }
                None => {
                    let expected = match next.get(&program.id) {
                        Some(v) => *v,
                        None => match self.store.latest_program(&program.id) {
                            Ok(latest) => latest.map_or(1, |p| p.version + 1),
                            Err(e) => return store_error(e),
                        },
                    };
                    if program.version != expected {
                        return error(
                            ErrorKind::Conflict,
                            format!("{}: the next version here is v{expected}; nothing imported", program.reference()),
                        );
                    }
                    next.insert(program.id.clone(), expected + 1);
                    fresh.push(program);
                }
            }
        }
        for program in &fresh {
            if let Err(e) = self.store.put_program(program) {
                // Checked above; only a storage failure gets here.
                return store_error(e);
            }
        }
        if let Err(e) = self.relearn_prior() {
            tracing::error!(error = %e, "cannot relearn the prior");
        }
        tracing::info!(stored = fresh.len(), unchanged, "programs imported");
        Reply::Imported { stored: fresh.len() as u32, unchanged }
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

    /// The jobs and robots changed since the last call, as they are now.
    pub fn take_changes(&mut self) -> FleetChanges {
        let changes = std::mem::take(&mut self.changes);
        FleetChanges {
            jobs: changes.jobs.iter().filter_map(|id| self.jobs.get(id).cloned()).collect(),
            robots: changes.robots.iter().filter_map(|id| self.robots.get(id).map(|e| e.state.clone())).collect(),
            programs: changes.programs,
        }
    }

    fn save(&mut self, record: JobRecord) -> Result<(), StoreError> {
        self.store.put_job(&record)?;
        self.changes.jobs.insert(record.job.id.clone());
        self.jobs.insert(record.job.id.clone(), record);
        Ok(())
    }

    /// Answers one API request.
    pub fn handle_request(&mut self, request: Request, now: TimestampMs) -> (Reply, Vec<Outbound>) {
        let mut out = Vec::new();
        let reply = match request {
            Request::UploadProgram(program) => match self.store.put_program(&program) {
                Ok(()) => {
                    tracing::info!(program = %program.reference(), "program stored");
                    if let Err(e) = self.relearn_prior() {
                        tracing::error!(error = %e, "cannot relearn the prior");
                    }
                    Reply::ProgramStored(program.reference())
                }
                Err(e) => store_error(e),
            },
            Request::ListProgramVersions(id) => match self.store.program_versions(&id) {
                Ok(list) if list.is_empty() => error(ErrorKind::NotFound, format!("no program {id}")),
                Ok(list) => Reply::ProgramVersions(list),
                Err(e) => store_error(e),
            },
            Request::ImportPrograms(programs) => self.import(programs),
            Request::ProgramsAtShelf { store, aisle, bay, board } => self.programs_at_shelf(&store, aisle, bay, board),
            Request::GetPrior => Reply::Prior(self.prior.clone()),
            Request::GetProgram { id, version } => {
                let found = match version {
                    Some(v) => self.store.program(&id, v),
                    None => self.store.latest_program(&id),
                };
                match found {
                    Ok(Some(p)) => Reply::Program(p),
                    Ok(None) => error(ErrorKind::NotFound, format!("no program {id}{}", version.map(|v| format!(" version {v}")).unwrap_or_default())),
                    Err(e) => store_error(e),
                }
            }
            Request::ListPrograms => match self.store.latest_programs() {
                Ok(list) => Reply::Programs(
                    list.into_iter()
                        .map(|p| ProgramSummary { id: p.id, latest_version: p.version, product: p.product.name, goal: p.goal })
                        .collect(),
                ),
                Err(e) => store_error(e),
            },
            Request::SubmitJob(spec) => self.submit(spec, now),
            Request::GetJob(id) => match self.jobs.get(&id) {
                Some(r) => Reply::Job(r.clone()),
                None => error(ErrorKind::NotFound, format!("no job {id}")),
            },
            Request::ListJobs { offset, limit } => Reply::Jobs {
                total: self.jobs.len() as u32,
                jobs: self.jobs.values().skip(offset as usize).take(limit as usize).cloned().collect(),
            },
            Request::CancelJob(id) => self.cancel(&id, now, &mut out),
            Request::ListRobots => Reply::Robots(self.robot_states()),
            Request::PauseRobot(id) | Request::ResumeRobot(id) if !self.robots.contains_key(&id) => {
                error(ErrorKind::NotFound, format!("no robot {id}"))
            }
            Request::PauseRobot(id) => {
                let entry = self.robots.get_mut(&id).expect("checked above");
                entry.paused_by_operator = true;
                out.push(Outbound { store: entry.state.store.clone(), robot: id, command: Command::Pause });
                Reply::Done
            }
            Request::ResumeRobot(id) => {
                let entry = self.robots.get_mut(&id).expect("checked above");
                entry.paused_by_operator = false;
                out.push(Outbound { store: entry.state.store.clone(), robot: id, command: Command::Resume });
                Reply::Done
            }
        };
        (reply, out)
    }

    fn submit(&mut self, spec: JobSpec, now: TimestampMs) -> Reply {
        let program = match spec.program_version {
            Some(v) => self.store.program(&spec.program, v),
            None => self.store.latest_program(&spec.program),
        };
        let program = match program {
            Ok(Some(p)) => p,
            Ok(None) => return error(ErrorKind::NotFound, format!("no program {} to run", spec.program)),
            Err(e) => return store_error(e),
        };
        // Reject at intake what can never run, rather than failing later.
        if let Err(e) = program.goal.slots(&program.product, &spec.shelf.geometry) {
            return error(ErrorKind::BadRequest, format!("program {} does not fit {}: {e}", program.reference(), spec.shelf));
        }
        let number = match self.store.next_job_number() {
            Ok(n) => n,
            Err(e) => return store_error(e),
        };
        let id = JobId::new(format!("job-{number:06}")).expect("generated ids are valid");
        let job = RestockJob {
            id: id.clone(),
            store: spec.store,
            shelf: spec.shelf,
            program: program.reference(),
            quantity: spec.quantity,
            priority: spec.priority,
            created_ms: now,
            not_before_ms: spec.not_before_ms,
            deadline_ms: spec.deadline_ms,
        };
        match self.save(JobRecord::queued(job, now)) {
            Ok(()) => {
                tracing::info!(job = %id, program = %program.reference(), "job queued");
                Reply::JobAccepted(id)
            }
            Err(e) => store_error(e),
        }
    }

    fn cancel(&mut self, id: &JobId, now: TimestampMs, out: &mut Vec<Outbound>) -> Reply {
        let Some(mut record) = self.jobs.get(id).cloned() else {
            return error(ErrorKind::NotFound, format!("no job {id}"));
        };
        if record.state.is_terminal() {
            return error(ErrorKind::Conflict, format!("job {id} is already {}", record.state.name()));
        }
        if let Some(robot) = record.state.robot().cloned() {
            if let Some(entry) = self.robots.get_mut(&robot) {
                entry.holding = None;
                out.push(Outbound { store: entry.state.store.clone(), robot, command: Command::Cancel { job: id.clone(), attempt: record.attempt } });
            }
        }
        record.transition(JobState::Cancelled { reason: "cancelled by operator".into() }, now);
        match self.save(record) {
            Ok(()) => Reply::Done,
            Err(e) => store_error(e),
        }
    }

    /// Matches queued jobs with idle robots: by priority (high first), then
    /// deadline (soonest first, none last), then age. Idle robots are
    /// indexed by store once per call, so a pass costs O(jobs + robots).
    pub fn dispatch(&mut self, now: TimestampMs) -> Vec<Outbound> {
        let mut queued: Vec<&JobRecord> = self
            .jobs
            .values()
            .filter(|r| r.state == JobState::Queued && r.job.not_before_ms.is_none_or(|t| t <= now))
            .collect();
        if queued.is_empty() {
            return Vec::new();
        }
        queued.sort_by_key(|r| (std::cmp::Reverse(r.job.priority), r.job.deadline_ms.unwrap_or(u64::MAX), r.job.created_ms, r.job.id.clone()));
        let queued: Vec<JobId> = queued.into_iter().map(|r| r.job.id.clone()).collect();
        let mut idle: BTreeMap<StoreId, Vec<RobotId>> = BTreeMap::new();
        for e in self.robots.values() {
            if e.online && e.reported && !e.paused_by_operator && e.holding.is_none() && e.state.status == RobotStatus::Idle {
                idle.entry(e.state.store.clone()).or_default().push(e.state.robot.clone());
            }
        }
        let mut out = Vec::new();
        let mut incapable: BTreeMap<JobId, String> = BTreeMap::new();
        for id in queued {
            let store_id = self.jobs[&id].job.store.clone();
            let job_aisle = self.jobs[&id].job.shelf.aisle;
            let Some((product, needed)) = self.requirements(&self.jobs[&id].job.program.clone()) else { continue };
            // Nobody online in the store can run it: say so.
            let online: Vec<&RobotEntry> = self.robots.values().filter(|e| e.online && e.state.store == store_id).collect();
            if !online.is_empty() {
                let reasons: Vec<String> = online.iter().filter_map(|e| e.state.capabilities.can_run(&product, &needed).err()).collect();
                if reasons.len() == online.len() {
                    incapable.insert(id.clone(), format!("no capable robot in store {store_id}: {}", reasons[0]));
                    continue;
                }
            }
            // The capable idle robot nearest the shelf's aisle, then by id.
            let robots = &self.robots;
            let Some(candidates) = idle.get_mut(&store_id) else { continue };
            let best = candidates
                .iter()
                .enumerate()
                .filter(|(_, r)| robots[*r].state.capabilities.can_run(&product, &needed).is_ok())
                .min_by_key(|(_, r)| (robots[*r].state.aisle.abs_diff(job_aisle), (*r).clone()))
                .map(|(i, _)| i);
            let Some(best) = best else { continue };
            let robot = candidates.remove(best);
            let mut record = self.jobs[&id].clone();
            let mut job = record.job.clone();
            if let Quantity::Items(n) = job.quantity {
                let remaining = n.saturating_sub(record.placed_before);
                if remaining == 0 {
                    // Earlier attempts placed everything before they ended.
                    let holder = record.history.iter().rev().find_map(|t| t.state.robot().cloned()).unwrap_or_else(|| robot.clone());
                    record.transition(JobState::Completed { robot: holder, attempt: record.attempt }, now);
                    if let Err(e) = self.save(record) {
                        tracing::error!(job = %id, error = %e, "cannot persist completion");
                    }
                    idle.entry(store_id).or_default().insert(0, robot);
                    continue;
                }
                job.quantity = Quantity::Items(remaining);
            }
            record.attempt += 1;
            record.waiting = None;
            let attempt = record.attempt;
            record.transition(JobState::Assigned { robot: robot.clone(), attempt }, now);
            if let Err(e) = self.save(record) {
                tracing::error!(job = %id, error = %e, "cannot persist assignment; job stays queued");
                continue;
            }
            Metrics::bump(&self.metrics.jobs_assigned);
            let entry = self.robots.get_mut(&robot).expect("robot indexed above");
            entry.holding = Some((id.clone(), attempt, now));
            tracing::info!(job = %id, %robot, attempt, "job assigned");
            out.push(Outbound { store: store_id, robot, command: Command::Assign { job, attempt, assigned_at_us: protocol::now_us() } });
        }
        // Only jobs left waiting get a reason (one write when it changes).
        self.explain_waiting(now, &incapable);
        out
    }

    /// The product and action primitives a program needs, cached per
    /// version (programs are immutable).
    fn requirements(&mut self, program: &ProgramRef) -> Option<(protocol::Product, Vec<protocol::Primitive>)> {
        if let Some(r) = self.requirements.get(program) {
            return Some(r.clone());
        }
        match self.store.program(&program.id, program.version) {
            Ok(Some(p)) => {
                let mut needed: Vec<protocol::Primitive> = p.actions.iter().flat_map(|a| a.primitives.iter().copied()).collect();
                needed.sort_by_key(|x| *x as u8);
                needed.dedup();
                let r = (p.product, needed);
                self.requirements.insert(program.clone(), r.clone());
                Some(r)
            }
            Ok(None) => {
                tracing::error!(%program, "queued job's program is missing");
                None
            }
            Err(e) => {
                tracing::error!(%program, error = %e, "cannot read a job's program");
                None
            }
        }
    }

    /// Records on every queued job why it is not running, from the robots
    /// of its store; persisted only when the reason changes.
    fn explain_waiting(&mut self, now: TimestampMs, incapable: &BTreeMap<JobId, String>) {
        if !self.jobs.values().any(|r| r.state == JobState::Queued) {
            return;
        }
        // Per store: robots known, online, online and not paused.
        let mut census: BTreeMap<&StoreId, (usize, usize, usize)> = BTreeMap::new();
        for e in self.robots.values() {
            let c = census.entry(&e.state.store).or_default();
            c.0 += 1;
            if e.online {
                c.1 += 1;
                if !e.paused_by_operator {
                    c.2 += 1;
                }
            }
        }
        let mut changed = Vec::new();
        for record in self.jobs.values().filter(|r| r.state == JobState::Queued) {
            let store = &record.job.store;
            let (known, online, active) = census.get(store).copied().unwrap_or_default();
            let reason = if record.job.not_before_ms.is_some_and(|t| t > now) {
                "waiting for its start time".to_string()
            } else if let Some(why) = incapable.get(&record.job.id) {
                why.clone()
            } else if known == 0 {
                format!("no robot in store {store}")
            } else if online == 0 {
                format!("no robot of store {store} is online")
            } else if active == 0 {
                format!("every online robot of store {store} is paused")
            } else {
                format!("all {online} online robot(s) of store {store} are busy")
            };
            if record.waiting.as_deref() != Some(reason.as_str()) {
                let mut updated = record.clone();
                updated.waiting = Some(reason);
                changed.push(updated);
            }
        }
        for record in changed {
            if let Err(e) = self.save(record) {
                tracing::error!(error = %e, "cannot persist a waiting reason");
            }
        }
    }

    /// Puts a held job back in the queue (robot lost, assignment timed out).
    fn requeue(&mut self, id: &JobId, why: &str, now: TimestampMs) {
        let Some(mut record) = self.jobs.get(id).cloned() else { return };
        if record.state.is_terminal() || record.state == JobState::Queued {
            return;
        }
        if let Some(robot) = record.state.robot() {
            if let Some(entry) = self.robots.get_mut(robot) {
                if entry.holding.as_ref().is_some_and(|(j, _, _)| j == id) {
                    entry.holding = None;
                }
            }
        }
        tracing::warn!(job = %id, why, "job re-queued");
        record.placed_before = record.progress.placed;
        record.progress.total = record.progress.placed;
        record.transition(JobState::Queued, now);
        Metrics::bump(&self.metrics.jobs_requeued);
        if let Err(e) = self.save(record) {
            tracing::error!(job = %id, error = %e, "cannot persist re-queue");
        }
    }

    /// A robot's liveliness token appeared or disappeared.
    pub fn on_liveliness(&mut self, store: StoreId, robot: RobotId, alive: bool, now: TimestampMs) {
        let entry = self.robots.entry(robot.clone()).or_insert_with(|| RobotEntry {
            state: RobotState {
                robot: robot.clone(),
                store: store.clone(),
                status: RobotStatus::Offline,
                battery: 0.0,
                current_job: None,
                progress: Progress::default(),
                seq: 0,
                at_ms: now,
                aisle: 0,
                capabilities: protocol::Capabilities { max_grasp_m: 0.0, primitives: Vec::new() },
            },
            online: false,
            reported: false,
            paused_by_operator: false,
            holding: None,
            shown_battery: -1.0,
        });
        if alive {
            tracing::info!(%robot, %store, "robot online");
            entry.online = true;
            entry.reported = false;
            // A restarted agent counts its state from 1 again.
            entry.state.seq = 0;
            return;
        }
        if entry.holding.is_some() {
            tracing::warn!(%robot, "robot offline while holding a job");
        } else {
            tracing::info!(%robot, "robot offline");
        }
        entry.online = false;
        entry.reported = false;
        entry.state.status = RobotStatus::Offline;
        entry.state.at_ms = now;
        self.changes.robots.insert(robot.clone());
        let state = entry.state.clone();
        let held = entry.holding.take();
        if let Err(e) = self.store.put_robot(&state) {
            tracing::error!(%robot, error = %e, "cannot persist robot state");
        }
        if let Some((job, _, _)) = held {
            self.requeue(&job, "robot went offline", now);
        }
    }

    /// A robot's periodic state. `key_robot`/`key_store` come from the key
    /// it arrived on and must match the payload.
    pub fn on_state(&mut self, key_store: &StoreId, key_robot: &RobotId, state: RobotState, now: TimestampMs) -> Vec<Outbound> {
        Metrics::bump(&self.metrics.state_messages);
        if &state.robot != key_robot || &state.store != key_store {
            Metrics::bump(&self.metrics.rejected_messages);
            tracing::warn!(key = %format!("{key_store}/{key_robot}"), payload = %format!("{}/{}", state.store, state.robot), "state payload does not match its key");
            return Vec::new();
        }
        let mut out = Vec::new();
        let entry = self.robots.entry(state.robot.clone()).or_insert_with(|| RobotEntry {
            state: state.clone(),
            online: true,
            reported: false,
            paused_by_operator: false,
            holding: None,
            shown_battery: -1.0,
        });
        if entry.reported && state.seq <= entry.state.seq {
            return out; // late or duplicate
        }
        let changed = entry.state.status != state.status || entry.state.current_job != state.current_job || !entry.reported;
        // The live feed carries what a person can see change: not the
        // sequence number, nor battery noise below one percent.
        let visible = changed
            || entry.state.progress != state.progress
            || entry.state.aisle != state.aisle
            || (entry.shown_battery - state.battery).abs() >= 0.01;
        if visible {
            entry.shown_battery = state.battery;
            self.changes.robots.insert(state.robot.clone());
        }
        entry.state = state;
        entry.online = true;
        entry.reported = true;
        if changed {
            if let Err(e) = self.store.put_robot(&entry.state) {
                tracing::error!(robot = %entry.state.robot, error = %e, "cannot persist robot state");
            }
        }
        // Reconcile what the robot says it is doing with what we think.
        let claimed = entry.state.current_job.clone();
        let held = entry.holding.clone();
        let robot = entry.state.robot.clone();
        let store = entry.state.store.clone();
        match (&held, &claimed) {
            (Some((job, attempt, since)), None) if now.saturating_sub(*since) > self.rules.restart_grace_ms.max(3_000) => {
                // The robot is idle but should hold a job: the assignment was
                // lost (robot restarted, or the command never arrived).
                let (job, attempt) = (job.clone(), *attempt);
                if self.jobs.get(&job).is_some_and(|r| r.attempt == attempt) {
                    self.requeue(&job, "robot is idle but held the job", now);
                }
            }
            (held, Some((job, attempt))) => {
                let ours = held.as_ref().is_some_and(|(j, a, _)| j == job && a == attempt);
                let current = self.jobs.get(job).is_some_and(|r| r.attempt == *attempt && !r.state.is_terminal() && r.state.robot() == Some(&robot));
                if !ours && current {
                    // We lost track (e.g. after a restart) but the job is the
                    // robot's: adopt it.
                    if let Some(entry) = self.robots.get_mut(&robot) {
                        entry.holding = Some((job.clone(), *attempt, now));
                    }
                } else if !ours && !current {
                    // Working on something that is no longer its job.
                    out.push(Outbound { store, robot, command: Command::Cancel { job: job.clone(), attempt: *attempt } });
                }
            }
            _ => {}
        }
        out
    }

    /// A job report from a robot that arrived on `key_robot`'s event key.
    pub fn on_report(&mut self, key_robot: &RobotId, report: JobReport, now: TimestampMs) {
        if &report.robot != key_robot {
            Metrics::bump(&self.metrics.rejected_messages);
            tracing::warn!(key = %key_robot, payload = %report.robot, "report payload does not match its key");
            return;
        }
        let Some(mut record) = self.jobs.get(&report.job).cloned() else {
            Metrics::bump(&self.metrics.stale_reports);
            tracing::warn!(job = %report.job, robot = %report.robot, "report for an unknown job");
            return;
        };
        let holder_matches = record.state.robot() == Some(&report.robot);
        if record.attempt != report.attempt || record.state.is_terminal() || !holder_matches {
            Metrics::bump(&self.metrics.stale_reports);
            tracing::debug!(job = %report.job, attempt = report.attempt, current = record.attempt, "stale report ignored");
            return;
        }
        let robot = report.robot.clone();
        let attempt = report.attempt;
        let mut release = false;
        match report.event {
            JobEvent::Started { total } => {
                let before = record.placed_before;
                record.progress = Progress { placed: before, total: before.saturating_add(total) };
                if matches!(record.state, JobState::Assigned { .. }) {
                    record.transition(JobState::Running { robot: robot.clone(), attempt }, now);
                }
            }
            JobEvent::Placed { placed, total, .. } => {
                // Counts continue those of earlier attempts; reordered
                // reports never move progress backwards.
                let before = record.placed_before;
                let (placed, total) = (before.saturating_add(placed), before.saturating_add(total));
                record.progress = Progress { placed: placed.max(record.progress.placed).min(total), total };
                if matches!(record.state, JobState::Assigned { .. }) {
                    record.transition(JobState::Running { robot: robot.clone(), attempt }, now);
                }
            }
            JobEvent::Completed { placed } => {
                let placed = record.placed_before.saturating_add(placed);
                record.progress.total = record.progress.total.max(placed);
                record.progress.placed = placed.max(record.progress.placed).min(record.progress.total);
                record.transition(JobState::Completed { robot: robot.clone(), attempt }, now);
                release = true;
                tracing::info!(job = %record.job.id, %robot, placed, "job completed");
            }
            JobEvent::Failed { reason, .. } => {
                let failures = record.history.iter().filter(|t| matches!(t.state, JobState::Failed { .. })).count() as u32 + 1;
                record.transition(JobState::Failed { reason: reason.clone(), attempt }, now);
                if failures < self.rules.max_attempts {
                    record.placed_before = record.progress.placed;
                    record.progress.total = record.progress.placed;
                    record.transition(JobState::Queued, now);
                    tracing::warn!(job = %record.job.id, %robot, %reason, failures, "job failed; retrying");
                } else {
                    tracing::error!(job = %record.job.id, %robot, %reason, "job failed for good");
                }
                release = true;
            }
            JobEvent::Cancelled { .. } => {
                record.transition(JobState::Cancelled { reason: format!("stopped on robot {robot}") }, now);
                release = true;
            }
        }
        if let Err(e) = self.save(record) {
            tracing::error!(job = %report.job, error = %e, "cannot persist job report");
        }
        if release {
            if let Some(entry) = self.robots.get_mut(&robot) {
                if entry.holding.as_ref().is_some_and(|(j, a, _)| *j == report.job && *a == attempt) {
                    entry.holding = None;
                }
            }
        }
    }

    /// Periodic housekeeping: assignments not started in time are taken back;
    /// after the restart grace period, in-flight jobs nobody claimed are
    /// re-queued.
    pub fn tick(&mut self, now: TimestampMs) {
        let timeout = self.rules.assign_timeout_ms;
        let expired: Vec<JobId> = self
            .jobs
            .values()
            .filter(|r| matches!(r.state, JobState::Assigned { .. }))
            .filter(|r| r.history.last().is_some_and(|t| now.saturating_sub(t.at_ms) > timeout))
            .filter(|r| {
                // Only if the robot does not claim it.
                r.state.robot().and_then(|id| self.robots.get(id)).is_none_or(|e| e.state.current_job.as_ref().map(|(j, _)| j) != Some(&r.job.id))
            })
            .map(|r| r.job.id.clone())
            .collect();
        for id in expired {
            self.requeue(&id, "robot did not start the job in time", now);
        }
        if !self.reconciled && now.saturating_sub(self.started_ms) >= self.rules.restart_grace_ms {
            self.reconciled = true;
            self.reconcile(now);
        }
    }

    /// Re-queues the jobs that were in flight at load time, unless their
    /// robot is online and working on them (same attempt).
    pub fn reconcile(&mut self, now: TimestampMs) {
        let candidates = std::mem::take(&mut self.in_flight_at_load);
        let orphaned: Vec<JobId> = candidates
            .iter()
            .filter_map(|(id, attempt)| self.jobs.get(id).filter(|r| r.attempt == *attempt))
            .filter(|r| matches!(r.state, JobState::Assigned { .. } | JobState::Running { .. }))
            .filter(|r| {
                let claimed = r.state.robot().and_then(|id| self.robots.get(id)).is_some_and(|e| {
                    e.online && e.reported && e.state.current_job.as_ref() == Some(&(r.job.id.clone(), r.attempt))
                });
                !claimed
            })
            .map(|r| r.job.id.clone())
            .collect();
        for id in orphaned {
            self.requeue(&id, "in flight at restart and not claimed by its robot", now);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::messages::robot_to_coordinator::SlotIndex;
    use protocol::*;
    use skill_store::MemoryStore;

    const T0: TimestampMs = 1_000_000;

    fn rules() -> FleetRules {
        FleetRules { max_attempts: 2, assign_timeout_ms: 5_000, restart_grace_ms: 2_000, prior_strength: 200.0 }
    }

    fn fleet_with_program() -> Fleet {
        let store: Arc<dyn Store> = Arc::new(MemoryStore::new());
        store.put_program(&crate::demo::sample_programs()[1]).unwrap();
        Fleet::load(store, rules(), Arc::default(), T0).unwrap()
    }

    fn rid(s: &str) -> RobotId {
        RobotId::new(s).unwrap()
    }

    fn sid(s: &str) -> StoreId {
        StoreId::new(s).unwrap()
    }

    fn idle(robot: &str, store: &str, seq: u64) -> RobotState {
        RobotState {
            robot: rid(robot),
            store: sid(store),
            status: RobotStatus::Idle,
            battery: 1.0,
            current_job: None,
            progress: Progress::default(),
            seq,
            at_ms: T0,
            aisle: 1,
            capabilities: Capabilities::fetch(),
        }
    }

    fn bring_online(fleet: &mut Fleet, robot: &str, store: &str) {
        fleet.on_liveliness(sid(store), rid(robot), true, T0);
        fleet.on_state(&sid(store), &rid(robot), idle(robot, store, 1), T0);
    }

    fn submit(fleet: &mut Fleet, store: &str, priority: u8, now: TimestampMs) -> JobId {
        let spec = JobSpec {
            store: sid(store),
            shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
            program: ProgramId::new("cereal-boxes").unwrap(),
            program_version: None,
            quantity: Quantity::Fill,
            priority,
            not_before_ms: None,
            deadline_ms: None,
        };
        match fleet.handle_request(Request::SubmitJob(spec), now).0 {
            Reply::JobAccepted(id) => id,
            other => panic!("{other:?}"),
        }
    }

    fn report(robot: &str, job: &JobId, attempt: u32, event: JobEvent) -> JobReport {
        JobReport { robot: rid(robot), job: job.clone(), attempt, seq: 1, event }
    }

    fn assigned(out: &[Outbound]) -> Vec<(String, String, u32)> {
        out.iter()
            .filter_map(|o| match &o.command {
                Command::Assign { job, attempt, .. } => Some((o.robot.to_string(), job.id.to_string(), *attempt)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn high_priority_job_submitted_last_is_served_first() {
        let mut fleet = fleet_with_program();
        let low = submit(&mut fleet, "store-a", 1, T0);
        let high = submit(&mut fleet, "store-a", 9, T0 + 1);
        bring_online(&mut fleet, "fetch-1", "store-a");
        let out = fleet.dispatch(T0 + 2);
        assert_eq!(assigned(&out), [("fetch-1".into(), high.to_string(), 1)]);
        assert_eq!(fleet.job(&low).unwrap().state, JobState::Queued);
    }

    #[test]
    fn jobs_only_go_to_idle_robots_of_their_store() {
        let mut fleet = fleet_with_program();
        let job = submit(&mut fleet, "store-b", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        assert!(fleet.dispatch(T0).is_empty());
        assert_eq!(fleet.job(&job).unwrap().waiting.as_deref(), Some("no robot in store store-b"));
        bring_online(&mut fleet, "fetch-2", "store-b");
        assert_eq!(assigned(&fleet.dispatch(T0)), [("fetch-2".into(), job.to_string(), 1)]);
        assert_eq!(fleet.job(&job).unwrap().waiting, None);
        // The robot now holds a job: nothing more goes to it.
        let next = submit(&mut fleet, "store-b", 1, T0);
        assert!(fleet.dispatch(T0).is_empty());
        assert_eq!(fleet.job(&next).unwrap().waiting.as_deref(), Some("all 1 online robot(s) of store store-b are busy"));
        fleet.on_liveliness(sid("store-b"), rid("fetch-2"), false, T0 + 1);
        fleet.dispatch(T0 + 2);
        assert_eq!(fleet.job(&next).unwrap().waiting.as_deref(), Some("no robot of store store-b is online"));
    }

    #[test]
    fn failed_job_is_retried_then_fails_for_good_with_its_reason() {
        let mut fleet = fleet_with_program();
        let job = submit(&mut fleet, "store-a", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        fleet.dispatch(T0);
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Failed { reason: "gripper slipped".into(), placed: 0 }), T0 + 1);
        assert_eq!(fleet.job(&job).unwrap().state, JobState::Queued);
        assert_eq!(assigned(&fleet.dispatch(T0 + 2)), [("fetch-1".into(), job.to_string(), 2)]);
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 2, JobEvent::Failed { reason: "slot blocked".into(), placed: 0 }), T0 + 3);
        let record = fleet.job(&job).unwrap();
        assert_eq!(record.state, JobState::Failed { reason: "slot blocked".into(), attempt: 2 });
        assert!(record.history.iter().any(|t| t.state == JobState::Failed { reason: "gripper slipped".into(), attempt: 1 }));
    }

    #[test]
    fn reports_from_an_old_attempt_or_another_robot_are_ignored() {
        let mut fleet = fleet_with_program();
        let job = submit(&mut fleet, "store-a", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        bring_online(&mut fleet, "fetch-2", "store-a");
        fleet.dispatch(T0);
        let holder = fleet.job(&job).unwrap().state.robot().unwrap().to_string();
        let other = if holder == "fetch-1" { "fetch-2" } else { "fetch-1" };
        fleet.on_report(&rid(other), report(other, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
        fleet.on_report(&rid(&holder), report(&holder, &job, 7, JobEvent::Completed { placed: 3 }), T0 + 1);
        // A report whose payload names another robot than its key.
        fleet.on_report(&rid(other), report(&holder, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
        assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { .. }));
        assert_eq!(Metrics::get(&fleet.metrics().stale_reports), 2);
        assert_eq!(Metrics::get(&fleet.metrics().rejected_messages), 1);
        // Reordered progress never goes backwards; duplicates are harmless.
        let placed = |n| JobEvent::Placed { slot: SlotIndex { row: 0, column: 0, stack: 0 }, placed: n, total: 3 };
        fleet.on_report(&rid(&holder), report(&holder, &job, 1, JobEvent::Started { total: 3 }), T0 + 2);
        fleet.on_report(&rid(&holder), report(&holder, &job, 1, placed(2)), T0 + 3);
        fleet.on_report(&rid(&holder), report(&holder, &job, 1, placed(1)), T0 + 4);
        assert_eq!(fleet.job(&job).unwrap().progress, Progress { placed: 2, total: 3 });
        fleet.on_report(&rid(&holder), report(&holder, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 5);
        fleet.on_report(&rid(&holder), report(&holder, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 6);
        let record = fleet.job(&job).unwrap();
        assert!(matches!(record.state, JobState::Completed { .. }));
        assert_eq!(record.history.iter().filter(|t| matches!(t.state, JobState::Completed { .. })).count(), 1);
    }

    #[test]
    fn lost_robot_has_its_job_requeued_for_another() {
        let mut fleet = fleet_with_program();
        let job = submit(&mut fleet, "store-a", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        fleet.dispatch(T0);
        fleet.on_liveliness(sid("store-a"), rid("fetch-1"), false, T0 + 10);
        assert_eq!(fleet.job(&job).unwrap().state, JobState::Queued);
        assert_eq!(fleet.robot_states()[0].status, RobotStatus::Offline);
        bring_online(&mut fleet, "fetch-2", "store-a");
        assert_eq!(assigned(&fleet.dispatch(T0 + 20)), [("fetch-2".into(), job.to_string(), 2)]);
        // The first robot's late report from attempt 1 changes nothing.
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 30);
        assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { attempt: 2, .. }));
    }

    #[test]
    fn a_retried_item_job_is_assigned_only_the_remainder() {
        let mut fleet = fleet_with_program();
        let spec = JobSpec {
            store: sid("store-a"),
            shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
            program: ProgramId::new("cereal-boxes").unwrap(),
            program_version: None,
            quantity: Quantity::Items(3),
            priority: 1,
            not_before_ms: None,
            deadline_ms: None,
        };
        let Reply::JobAccepted(job) = fleet.handle_request(Request::SubmitJob(spec), T0).0 else { panic!() };
        bring_online(&mut fleet, "fetch-1", "store-a");
        fleet.dispatch(T0);
        let placed = |n| JobEvent::Placed { slot: SlotIndex { row: 0, column: n as u8 - 1, stack: 0 }, placed: n, total: 3 };
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Started { total: 3 }), T0 + 1);
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, placed(1)), T0 + 2);
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Failed { reason: "dropped an item".into(), placed: 1 }), T0 + 3);
        let out = fleet.dispatch(T0 + 4);
        let Command::Assign { job: sent, attempt, .. } = &out[0].command else { panic!("{out:?}") };
        assert_eq!((sent.quantity, *attempt), (Quantity::Items(2), 2));
        // The second attempt counts on from the first.
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 2, JobEvent::Started { total: 2 }), T0 + 5);
        assert_eq!(fleet.job(&job).unwrap().progress, Progress { placed: 1, total: 3 });
        fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 2, JobEvent::Completed { placed: 2 }), T0 + 6);
        assert_eq!(fleet.job(&job).unwrap().progress, Progress { placed: 3, total: 3 });
    }

    #[test]
    fn prior_learns_from_confirmed_programs() {
        let mut fleet = fleet_with_program();
        let first = fleet.take_prior_update().expect("initial prior announced");
        assert_eq!(first.programs_learned, 1);
        assert!(fleet.take_prior_update().is_none());
        let mut cans = crate::demo::sample_programs()[0].clone();
        let space = HypothesisSpace::new(true);
        let i = space.classify(&cans.goal).unwrap();
        fleet.handle_request(Request::UploadProgram(cans.clone()), T0);
        let second = fleet.take_prior_update().expect("prior changed");
        assert_eq!((second.revision, second.programs_learned), (first.revision + 1, 2));
        assert!(second.probabilities[i] > first.probabilities[i]);
        // A new version of the same program does not count twice.
        cans.version = 2;
        cans.provenance.parent_version = Some(1);
        fleet.handle_request(Request::UploadProgram(cans), T0);
        assert!(fleet.take_prior_update().is_none());
    }

    #[test]
    fn import_is_all_or_nothing() {
        let mut fleet = fleet_with_program();
        // The stored copy: sample_programs() stamps the current time.
        let Reply::Program(boxes) = fleet.handle_request(Request::GetProgram { id: ProgramId::new("cereal-boxes").unwrap(), version: Some(1) }, T0).0 else {
            panic!()
        };
        let cans = crate::demo::sample_programs()[0].clone();
        let mut boxes_v2 = boxes.clone();
        boxes_v2.version = 2;
        boxes_v2.provenance.parent_version = Some(1);
        boxes_v2.goal.columns = 2;
        // Same v1 again, a new v2 and a new program: stored 2, unchanged 1.
        let (reply, _) = fleet.handle_request(Request::ImportPrograms(vec![boxes_v2.clone(), cans.clone(), boxes.clone()]), T0);
        assert_eq!(reply, Reply::Imported { stored: 2, unchanged: 1 });
        // A conflicting v1 makes the whole bundle fail: the new program in it is not stored.
        let mut other = cans.clone();
        other.id = ProgramId::new("soda").unwrap();
        let mut clash = boxes.clone();
        clash.goal.stacks = 1;
        clash.goal.columns = 1;
        let (reply, _) = fleet.handle_request(Request::ImportPrograms(vec![other.clone(), clash]), T0);
        assert!(matches!(reply, Reply::Error { kind: ErrorKind::Conflict, .. }), "{reply:?}");
        let (reply, _) = fleet.handle_request(Request::GetProgram { id: other.id.clone(), version: None }, T0);
        assert!(matches!(reply, Reply::Error { kind: ErrorKind::NotFound, .. }));
        // A gap in versions is refused too.
        let mut v4 = boxes.clone();
        v4.version = 4;
        v4.provenance.parent_version = Some(2);
        let (reply, _) = fleet.handle_request(Request::ImportPrograms(vec![v4]), T0);
        assert!(matches!(reply, Reply::Error { kind: ErrorKind::Conflict, .. }), "{reply:?}");
    }

    #[test]
    fn jobs_go_to_the_nearest_capable_robot_or_say_why_not() {
        let mut fleet = fleet_with_program();
        let mut state = |robot: &str, aisle: u16, grasp: f32| {
            let mut s = idle(robot, "store-a", 1);
            s.aisle = aisle;
            s.capabilities.max_grasp_m = grasp;
            fleet.on_liveliness(sid("store-a"), rid(robot), true, T0);
            fleet.on_state(&sid("store-a"), &rid(robot), s, T0);
        };
        // Cereal boxes are 70 mm at their narrow side.
        state("fetch-1", 9, 0.10);
        state("fetch-2", 2, 0.10);
        state("fetch-3", 3, 0.05);
        let job = submit(&mut fleet, "store-a", 1, T0); // shelf in aisle 1
        let out = fleet.dispatch(T0);
        assert_eq!(assigned(&out), [("fetch-2".into(), job.to_string(), 1)], "nearest capable robot");
        // Only the small gripper is left idle, and fetch-1 is busy too once it takes the next.
        let second = submit(&mut fleet, "store-a", 1, T0);
        assert_eq!(assigned(&fleet.dispatch(T0)), [("fetch-1".into(), second.to_string(), 1)]);
        let third = submit(&mut fleet, "store-a", 1, T0);
        assert!(fleet.dispatch(T0).is_empty(), "fetch-3 cannot grasp a cereal box");
        assert_eq!(fleet.job(&third).unwrap().waiting.as_deref(), Some("all 3 online robot(s) of store store-a are busy"));
        // With only incapable robots online, the job says so.
        fleet.on_liveliness(sid("store-a"), rid("fetch-1"), false, T0 + 1);
        fleet.on_liveliness(sid("store-a"), rid("fetch-2"), false, T0 + 1);
        fleet.dispatch(T0 + 2);
        let waiting = fleet.job(&third).unwrap().waiting.clone().unwrap();
        assert!(waiting.starts_with("no capable robot in store store-a: cereal box (70 mm) is wider than the gripper opens (50 mm)"), "{waiting}");
    }

    #[test]
    fn a_robot_back_from_an_outage_is_told_to_drop_its_stale_attempt() {
        let mut fleet = fleet_with_program();
        let job = submit(&mut fleet, "store-a", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        bring_online(&mut fleet, "fetch-2", "store-a");
        fleet.dispatch(T0);
        let first = fleet.job(&job).unwrap().state.robot().unwrap().to_string();
        let second = if first == "fetch-1" { "fetch-2" } else { "fetch-1" };
        fleet.on_liveliness(sid("store-a"), rid(&first), false, T0 + 10);
        assert_eq!(assigned(&fleet.dispatch(T0 + 20)), [(second.to_string(), job.to_string(), 2)]);
        // The first robot comes back, still working on attempt 1.
        fleet.on_liveliness(sid("store-a"), rid(&first), true, T0 + 30);
        let mut working = idle(&first, "store-a", 1);
        working.status = RobotStatus::Working;
        working.current_job = Some((job.clone(), 1));
        let out = fleet.on_state(&sid("store-a"), &rid(&first), working, T0 + 40);
        assert_eq!(out, [Outbound { store: sid("store-a"), robot: rid(&first), command: Command::Cancel { job: job.clone(), attempt: 1 } }]);
        assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { attempt: 2, .. }));
        assert!(fleet.dispatch(T0 + 50).is_empty(), "the job is not handed out twice");
    }

    #[test]
    fn programs_are_addressed_by_shelf_location() {
        let mut fleet = fleet_with_program();
        fleet.handle_request(Request::UploadProgram(crate::demo::sample_programs()[0].clone()), T0);
        let at = |fleet: &mut Fleet, aisle| match fleet.handle_request(Request::ProgramsAtShelf { store: sid("store-a"), aisle, bay: 1, board: 1 }, T0).0 {
            Reply::Programs(list) => list.into_iter().map(|p| p.id.to_string()).collect::<Vec<_>>(),
            other => panic!("{other:?}"),
        };
        assert!(at(&mut fleet, 1).is_empty());
        submit(&mut fleet, "store-a", 1, T0); // cereal boxes at aisle 1
        let spec = JobSpec {
            store: sid("store-a"),
            shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
            program: ProgramId::new("tin-cans").unwrap(),
            program_version: None,
            quantity: Quantity::Fill,
            priority: 1,
            not_before_ms: None,
            deadline_ms: None,
        };
        fleet.handle_request(Request::SubmitJob(spec), T0 + 5);
        assert_eq!(at(&mut fleet, 1), ["tin-cans", "cereal-boxes"], "newest first");
        assert!(at(&mut fleet, 2).is_empty());
    }

    #[test]
    fn cancel_stops_a_running_job_on_its_robot() {
        let mut fleet = fleet_with_program();
        let job = submit(&mut fleet, "store-a", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        fleet.dispatch(T0);
        let (reply, out) = fleet.handle_request(Request::CancelJob(job.clone()), T0 + 1);
        assert_eq!(reply, Reply::Done);
        assert_eq!(out[0].command, Command::Cancel { job: job.clone(), attempt: 1 });
        assert!(matches!(fleet.job(&job).unwrap().state, JobState::Cancelled { .. }));
        let (reply, _) = fleet.handle_request(Request::CancelJob(job.clone()), T0 + 2);
        assert!(matches!(reply, Reply::Error { kind: ErrorKind::Conflict, .. }));
    }

    #[test]
    fn assignment_not_started_in_time_is_taken_back() {
        let mut fleet = fleet_with_program();
        let job = submit(&mut fleet, "store-a", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        fleet.dispatch(T0);
        fleet.tick(T0 + 4_000);
        assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { .. }));
        fleet.tick(T0 + 6_000);
        assert_eq!(fleet.job(&job).unwrap().state, JobState::Queued);
    }

    #[test]
    fn after_restart_unclaimed_jobs_are_requeued_and_claimed_ones_kept() {
        let store: Arc<dyn Store> = Arc::new(MemoryStore::new());
        store.put_program(&crate::demo::sample_programs()[1]).unwrap();
        let (kept, orphan) = {
            let mut fleet = Fleet::load(store.clone(), rules(), Arc::default(), T0).unwrap();
            let a = submit(&mut fleet, "store-a", 1, T0);
            let b = submit(&mut fleet, "store-b", 1, T0);
            bring_online(&mut fleet, "fetch-1", "store-a");
            bring_online(&mut fleet, "fetch-2", "store-b");
            assert_eq!(fleet.dispatch(T0).len(), 2);
            (a, b)
        };
        // "Restart": a new fleet over the same store.
        let mut fleet = Fleet::load(store, rules(), Arc::default(), T0 + 100).unwrap();
        fleet.on_liveliness(sid("store-a"), rid("fetch-1"), true, T0 + 200);
        let mut working = idle("fetch-1", "store-a", 5);
        working.status = RobotStatus::Working;
        working.current_job = Some((kept.clone(), 1));
        assert!(fleet.on_state(&sid("store-a"), &rid("fetch-1"), working, T0 + 300).is_empty());
        fleet.tick(T0 + 2_500);
        assert!(matches!(fleet.job(&kept).unwrap().state, JobState::Assigned { attempt: 1, .. }));
        assert_eq!(fleet.job(&orphan).unwrap().state, JobState::Queued);
    }

    #[test]
    fn the_live_feed_carries_visible_changes_only() {
        let mut fleet = fleet_with_program();
        bring_online(&mut fleet, "r1", "store-a");
        let first = fleet.take_changes();
        assert_eq!(first.robots.len(), 1);
        assert!(first.programs, "loading learned the prior from the stored program");
        // Ten periodic states with battery noise: nothing a person would see.
        for seq in 2..12 {
            let mut state = idle("r1", "store-a", seq);
            state.battery = 1.0 - 0.0005 * seq as f32;
            fleet.on_state(&sid("store-a"), &rid("r1"), state, T0);
        }
        assert!(fleet.take_changes().is_empty());
        let mut charging = idle("r1", "store-a", 12);
        charging.status = RobotStatus::Charging;
        fleet.on_state(&sid("store-a"), &rid("r1"), charging, T0);
        let changes = fleet.take_changes();
        assert_eq!(changes.robots.iter().map(|r| r.status).collect::<Vec<_>>(), [RobotStatus::Charging]);
        let job = submit(&mut fleet, "store-a", 1, T0);
        assert_eq!(fleet.take_changes().jobs.iter().map(|j| j.job.id.clone()).collect::<Vec<_>>(), [job]);
    }
}
