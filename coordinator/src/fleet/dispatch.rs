//! Dispatch: queued jobs to idle, capable robots of their store, and why
//! the others wait.

use std::collections::BTreeMap;

use protocol::messages::coordinator_to_robot::Command;
use protocol::{JobId, JobRecord, JobState, JobStateKind, ProgramRef, Quantity, RobotId, RobotStatus, StoreId, TimestampMs};

use super::robots::RobotEntry;
use super::{Fleet, Metrics, Outbound};

impl Fleet {
    /// The queued jobs, in id order.
    fn queued(&self) -> impl Iterator<Item = &JobRecord> + '_ {
        self.index.ids(JobStateKind::Queued).filter_map(|id| self.jobs.get(id))
    }

    /// Matches queued jobs with idle robots: by priority (high first), then
    /// deadline (soonest first, none last), then age. Idle robots are
    /// indexed by store once per call, so a pass costs O(queued jobs +
    /// robots), whatever the number of finished jobs.
    pub fn dispatch(&mut self, now: TimestampMs) -> Vec<Outbound> {
        let lease = self.rules.holder_lease_ms;
        let mut queued: Vec<&JobRecord> =
            self.queued().filter(|r| r.job.not_before_ms.is_none_or(|t| t <= now) && lease_ends(r, lease).is_none_or(|t| t <= now)).collect();
        if queued.is_empty() {
            // Jobs held back (start time, lease) still say why.
            self.explain_waiting(now, &BTreeMap::new());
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
    pub(super) fn explain_waiting(&mut self, now: TimestampMs, incapable: &BTreeMap<JobId, String>) {
        if self.index.count(JobStateKind::Queued) == 0 {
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
        for record in self.queued() {
            let store = &record.job.store;
            let (known, online, active) = census.get(store).copied().unwrap_or_default();
            let reason = if record.job.not_before_ms.is_some_and(|t| t > now) {
                "waiting for its start time".to_string()
            } else if let Some(until) = lease_ends(record, self.rules.holder_lease_ms).filter(|&t| t > now) {
                let holder = record.history.iter().rev().find_map(|t| t.state.robot().cloned());
                let holder = holder.map_or_else(|| "its last robot".to_string(), |r| r.to_string());
                format!("taken back from {holder}: waiting {} ms for its lease to run out", until - now)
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
