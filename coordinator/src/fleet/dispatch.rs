//! Dispatch: queued jobs to idle, capable robots of their store, and why
//! the others wait.

use std::collections::BTreeMap;

use protocol::messages::coordinator_to_robot::Command;
use protocol::{JobId, JobRecord, JobState, JobStateKind, ProgramRef, Quantity, RobotId, RobotStatus, StoreId, TimestampMs};

use super::{Fleet, Metrics, Outbound};

/// The charge a robot leaves the dock with, at least: a job that needs
/// more than this and the reserve cannot run on one charge.
const TOPPED_UP: f32 = 0.95;

impl Fleet {
    /// The queued jobs, in id order.
    fn queued(&self) -> impl Iterator<Item = &JobRecord> + '_ {
        self.index.ids(JobStateKind::Queued).filter_map(|id| self.jobs.get(id))
    }

    /// Matches queued jobs with idle robots: by priority (high first), then
    /// deadline (soonest first, none last), then age. Idle robots below
    /// `charge_below` go to the dock instead; a robot gets a job only if
    /// its charge covers the job and the drive back plus the reserve; at
    /// most `robots_per_aisle` robots work in one aisle. Idle robots are
    /// indexed by store once per call, so a pass costs O(queued jobs +
    /// robots), whatever the number of finished jobs.
    pub fn dispatch(&mut self, now: TimestampMs) -> Vec<Outbound> {
        let mut out = self.send_low_robots_to_charge(now);
        let lease = self.rules.holder_lease_ms;
        let mut queued: Vec<&JobRecord> =
            self.queued().filter(|r| r.job.not_before_ms.is_none_or(|t| t <= now) && lease_ends(r, lease).is_none_or(|t| t <= now)).collect();
        if queued.is_empty() {
            // Jobs held back (start time, lease) still say why.
            self.explain_waiting(now, &BTreeMap::new());
            return out;
        }
        queued.sort_by_key(|r| (std::cmp::Reverse(r.job.priority), r.job.deadline_ms.unwrap_or(u64::MAX), r.job.created_ms, r.job.id.clone()));
        let queued: Vec<(JobId, StoreId, ProgramRef)> = queued.into_iter().map(|r| (r.job.id.clone(), r.job.store.clone(), r.job.program.clone())).collect();
        // What the pass needs from the fleet, in one scan of it: the idle
        // robots of the stores with work, and per store and program whether
        // any online robot there could run it. Per job, the pass then looks
        // only at its store's idle robots, so a pass costs one scan of the
        // fleet plus the queue, not the queue times the fleet.
        let mut programs: BTreeMap<StoreId, Vec<StoreProgram>> = BTreeMap::new();
        for (_, store, program) in &queued {
            let listed = programs.get(store).is_some_and(|ps| ps.iter().any(|p| &p.program == program));
            if !listed {
                if let Some((product, needed)) = self.requirements(program) {
                    programs.entry(store.clone()).or_default().push(StoreProgram { program: program.clone(), product, needed, verdict: Verdict::NobodyOnline });
                }
            }
        }
        let mut idle: BTreeMap<StoreId, Vec<RobotId>> = BTreeMap::new();
        for e in self.robots.values() {
            let Some(store_programs) = programs.get_mut(&e.state.store).filter(|_| e.online) else { continue };
            for p in store_programs.iter_mut().filter(|p| p.verdict != Verdict::SomeCapable) {
                match e.state.capabilities.can_run(&p.product, &p.needed) {
                    Ok(()) => p.verdict = Verdict::SomeCapable,
                    Err(reason) if p.verdict == Verdict::NobodyOnline => p.verdict = Verdict::NoneCapable(reason),
                    Err(_) => {}
                }
            }
            if e.reported && !e.paused_by_operator && e.holding.is_none() && e.state.status == RobotStatus::Idle && e.charge_sent.is_none() {
                idle.entry(e.state.store.clone()).or_default().push(e.state.robot.clone());
            }
        }
        let mut in_aisle = self.robots_per_aisle_now();
        let mut held: BTreeMap<JobId, String> = BTreeMap::new();
        // Idle robots short of the charge a waiting job needs, which a full
        // charge would cover: sent to top up once the pass is done, unless
        // they got other work in it.
        let mut top_up: Vec<RobotId> = Vec::new();
        for (id, store_id, program) in queued {
            let job_aisle = self.jobs[&id].job.shelf.aisle;
            let working = in_aisle.get(&(store_id.clone(), job_aisle)).copied().unwrap_or(0);
            if working >= self.rules.robots_per_aisle {
                held.insert(id.clone(), format!("aisle {job_aisle} busy: {working} robot(s) working there (robots_per_aisle {})", self.rules.robots_per_aisle));
                continue;
            }
            let Some(StoreProgram { product, needed, verdict, .. }) = programs.get(&store_id).and_then(|ps| ps.iter().find(|p| p.program == program)) else {
                continue;
            };
            // Nobody online in the store can run it: say so.
            if let Verdict::NoneCapable(reason) = verdict {
                held.insert(id.clone(), format!("no capable robot in store {store_id}: {reason}"));
                continue;
            }
            // The capable idle robot nearest the shelf's aisle, then by id,
            // among those whose charge covers the job.
            let items = self.items_left(&self.jobs[&id]);
            let (energy, reserve) = (self.rules.energy, self.rules.battery_reserve);
            let robots = &self.robots;
            let Some(candidates) = idle.get_mut(&store_id) else { continue };
            let capable: Vec<(usize, &RobotId)> =
                candidates.iter().enumerate().filter(|(_, r)| robots[*r].state.capabilities.can_run(product, needed).is_ok()).collect();
            let charged = |r: &RobotId| robots[r].state.battery - energy.job_cost(robots[r].state.aisle, job_aisle, items) >= reserve;
            let best =
                capable.iter().filter(|(_, r)| charged(r)).min_by_key(|(_, r)| (robots[*r].state.aisle.abs_diff(job_aisle), (*r).clone())).map(|(i, _)| *i);
            let Some(best) = best else {
                if let Some((_, r)) = capable.iter().max_by(|a, b| robots[a.1].state.battery.total_cmp(&robots[b.1].state.battery)) {
                    let e = &robots[*r].state;
                    let need = energy.job_cost(e.aisle, job_aisle, items);
                    let full = need + reserve <= TOPPED_UP;
                    if full && !top_up.contains(&e.robot) {
                        top_up.push(e.robot.clone());
                    }
                    let then = if full { format!("; {} goes to charge for it", e.robot) } else { " (more than a full charge: split the job)".into() };
                    held.insert(
                        id.clone(),
                        format!(
                            "no idle robot has the charge for it: it needs {:.0}% plus the {:.0}% reserve; the best, {}, has {:.0}%{then}",
                            need * 100.0,
                            reserve * 100.0,
                            e.robot,
                            e.battery * 100.0
                        ),
                    );
                }
                continue;
            };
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
            *in_aisle.entry((store_id.clone(), job_aisle)).or_default() += 1;
            let entry = self.robots.get_mut(&robot).expect("robot indexed above");
            entry.holding = Some((id.clone(), attempt, now));
            tracing::info!(job = %id, %robot, attempt, "job assigned");
            out.push(Outbound { store: store_id, robot, command: Command::Assign { job, attempt, assigned_at_us: protocol::now_us() } });
        }
        for robot in top_up {
            let Some(entry) = self.robots.get_mut(&robot) else { continue };
            if entry.holding.is_none() && entry.charge_sent.is_none() && entry.state.status == RobotStatus::Idle {
                tracing::info!(%robot, battery = entry.state.battery, "sent to charge for a waiting job");
                entry.charge_sent = Some(now);
                out.push(Outbound { store: entry.state.store.clone(), robot, command: Command::Charge });
            }
        }
        // Only jobs left waiting get a reason (one write when it changes).
        self.explain_waiting(now, &held);
        out
    }

    /// Robots holding a job, per store and aisle of the job's shelf.
    fn robots_per_aisle_now(&self) -> BTreeMap<(StoreId, u16), usize> {
        let mut in_aisle = BTreeMap::new();
        for (job, _, _) in self.robots.values().filter_map(|e| e.holding.as_ref()) {
            if let Some(r) = self.jobs.get(job) {
                *in_aisle.entry((r.job.store.clone(), r.job.shelf.aisle)).or_default() += 1;
            }
        }
        in_aisle
    }

    /// Items a job still has to place: the remainder of a count, or the
    /// shelf's empty slots for a fill job.
    fn items_left(&self, record: &JobRecord) -> u16 {
        match record.job.quantity {
            Quantity::Items(n) => n.saturating_sub(record.placed_before),
            Quantity::Audit => 0,
            // A shelf not yet seen with this program: all of the goal's
            // slots on the job's shelf.
            Quantity::Fill => match self.shelf(&super::shelves::shelf_of(&record.job)).filter(|s| s.program == record.job.program) {
                Some(s) => s.slots.saturating_sub(s.filled.len() as u16),
                None => self.goal_slots(&record.job.program, &record.job.shelf.geometry).unwrap_or(protocol::job::MAX_QUANTITY),
            },
        }
    }

    /// Sends idle robots below `charge_below` to the dock (again every
    /// 10 s while they stay idle and low), and forgets the order once a
    /// robot charges or is above the threshold.
    fn send_low_robots_to_charge(&mut self, now: TimestampMs) -> Vec<Outbound> {
        let below = self.rules.charge_below;
        let mut out = Vec::new();
        for entry in self.robots.values_mut() {
            let s = &entry.state;
            if s.status == RobotStatus::Charging || s.battery >= TOPPED_UP {
                entry.charge_sent = None;
                continue;
            }
            if !entry.online {
                continue;
            }
            if s.battery >= below {
                // Sent to top up for a waiting job: the order stands until
                // the robot charges, and is given again if it was lost.
                if entry.charge_sent.is_some_and(|t| now.saturating_sub(t) >= super::robots::COMMAND_RESEND_MS) {
                    entry.charge_sent = None;
                }
                continue;
            }
            let idle = entry.reported && entry.holding.is_none() && s.status == RobotStatus::Idle && !entry.paused_by_operator;
            if idle && entry.charge_sent.is_none_or(|t| now.saturating_sub(t) >= super::robots::COMMAND_RESEND_MS) {
                tracing::info!(robot = %s.robot, battery = s.battery, "sent to charge");
                entry.charge_sent = Some(now);
                out.push(Outbound { store: s.store.clone(), robot: s.robot.clone(), command: Command::Charge });
            }
        }
        out
    }
    /// How many slots `program`'s goal has on a shelf of `geometry`.
    fn goal_slots(&self, program: &ProgramRef, geometry: &protocol::ShelfGeometry) -> Option<u16> {
        let p = self.storage.program(&program.id, program.version).ok().flatten()?;
        p.goal.slots(&p.product, geometry).ok().map(|slots| slots.len().min(usize::from(protocol::job::MAX_QUANTITY)) as u16)
    }

    /// The product and action primitives a program needs, cached per
    /// version (programs are immutable).
    pub(super) fn requirements(&mut self, program: &ProgramRef) -> Option<(protocol::Product, Vec<protocol::Primitive>)> {
        if let Some(r) = self.requirements.get(program) {
            return Some(r.clone());
        }
        match self.storage.program(&program.id, program.version) {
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
    pub(super) fn explain_waiting(&mut self, now: TimestampMs, held: &BTreeMap<JobId, String>) {
        if self.index.count(JobStateKind::Queued) == 0 {
            return;
        }
        // Per store: robots known, online, online and not paused, and of
        // those, charging (or sent to).
        let mut census: BTreeMap<&StoreId, (usize, usize, usize, usize)> = BTreeMap::new();
        for e in self.robots.values() {
            let c = census.entry(&e.state.store).or_default();
            c.0 += 1;
            if e.online {
                c.1 += 1;
                if !e.paused_by_operator {
                    c.2 += 1;
                    if e.holding.is_none() && (e.state.status == RobotStatus::Charging || e.charge_sent.is_some()) {
                        c.3 += 1;
                    }
                }
            }
        }
        let mut changed = Vec::new();
        for record in self.queued() {
            let store = &record.job.store;
            let (known, online, active, charging) = census.get(store).copied().unwrap_or_default();
            let reason = if record.job.not_before_ms.is_some_and(|t| t > now) {
                "waiting for its start time".to_string()
            } else if let Some(until) = lease_ends(record, self.rules.holder_lease_ms).filter(|&t| t > now) {
                let holder = record.history.iter().rev().find_map(|t| t.state.robot().cloned());
                let holder = holder.map_or_else(|| "its last robot".to_string(), |r| r.to_string());
                format!("taken back from {holder}: waiting {} ms for its lease to run out", until - now)
            } else if let Some(why) = held.get(&record.job.id) {
                why.clone()
            } else if known == 0 {
                format!("no robot in store {store}")
            } else if online == 0 {
                format!("no robot of store {store} is online")
            } else if active == 0 {
                format!("every online robot of store {store} is paused")
            } else if charging == active {
                format!("every online robot of store {store} is charging (below charge_below {:.0}%)", self.rules.charge_below * 100.0)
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
}

/// A program queued jobs of a store need, what it needs of a robot, and
/// whether any online robot of that store can run it.
struct StoreProgram {
    program: ProgramRef,
    product: protocol::Product,
    needed: Vec<protocol::Primitive>,
    verdict: Verdict,
}

#[derive(PartialEq)]
enum Verdict {
    NobodyOnline,
    SomeCapable,
    /// Every online robot of the store fails; the first one's reason.
    NoneCapable(String),
}

/// When a job taken back from the robot that held it (lost, stalled, or
/// unclaimed after a restart) may go to another: its last confirmation may
/// still let the first robot finish an item. Read from the history (a
/// held state followed by the queue), so it survives a restart. `None` for
/// jobs never held, or re-queued by their robot's own failure report.
pub(super) fn lease_ends(record: &JobRecord, lease_ms: u64) -> Option<TimestampMs> {
    let [.., before, last] = record.history.as_slice() else { return None };
    let taken_back = last.state == JobState::Queued && matches!(before.state, JobState::Assigned { .. } | JobState::Running { .. });
    taken_back.then(|| last.at_ms.saturating_add(lease_ms))
}
