//! A job's life: intake, cancellation, re-queueing and the reports of the
//! robot running it.

use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::messages::coordinator_to_robot::Command;
use protocol::messages::robot_to_coordinator::{AuditFindings, JobEvent, JobReport};
use protocol::{JobId, JobRecord, JobSpec, JobState, Progress, RestockJob, RobotId, TimestampMs};

use super::{error, store_error, Fleet, Metrics, Outbound};

impl Fleet {
    pub(super) fn submit(&mut self, spec: JobSpec, now: TimestampMs) -> Reply {
        let program = match spec.program_version {
            Some(v) => self.storage.program(&spec.program, v),
            None => self.storage.latest_program(&spec.program),
        };
        let program = match program {
            Ok(Some(p)) => p,
            Ok(None) => return error(ErrorKind::NotFound, format!("no program {} to run", spec.program)),
            Err(e) => return store_error(e),
        };
        // Reject at intake what can never run, rather than failing later:
        // a board the store does not have, more items than fit there.
        let spec = match self.check_against_layout(spec, &program) {
            Ok(spec) => spec,
            Err(why) => return error(ErrorKind::BadRequest, why),
        };
        let number = match self.storage.next_job_number() {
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
    /// A robot asks whether `attempt` of `job` is still its own (fencing).
    pub fn confirm_attempt(&self, robot: &RobotId, job: &JobId, attempt: u32) -> Reply {
        let Some(record) = self.jobs.get(job) else { return error(ErrorKind::NotFound, format!("no job {job}")) };
        let online = self.robots.get(robot).is_some_and(|e| e.online);
        if record.attempt == attempt && !record.state.is_terminal() && record.state.robot() == Some(robot) && online {
            return Reply::Done;
        }
        let now = match &record.state {
            s if s.is_terminal() => format!("it is {}", s.name()),
            s => match s.robot() {
                Some(r) if r != robot => format!("it is attempt {} on {r}", record.attempt),
                _ if record.attempt != attempt => format!("it is at attempt {}", record.attempt),
                _ if !online => "the robot is offline here".to_string(),
                _ => format!("it is {}", s.name()),
            },
        };
        error(ErrorKind::Conflict, format!("job {job} attempt {attempt} is no longer {robot}'s: {now}"))
    }

    /// A failed or cancelled job again, as a new job with the same spec
    /// and program version.
    pub(super) fn retry(&mut self, id: &JobId, now: TimestampMs) -> Reply {
        let Some(record) = self.jobs.get(id) else { return error(ErrorKind::NotFound, format!("no job {id}")) };
        if !matches!(record.state, JobState::Failed { .. } | JobState::Cancelled { .. }) {
            return error(ErrorKind::Conflict, format!("job {id} is {}: only a failed or cancelled job is retried", record.state.name()));
        }
        let job = &record.job;
        let spec = JobSpec {
            store: job.store.clone(),
            shelf: job.shelf.clone(),
            program: job.program.id.clone(),
            program_version: Some(job.program.version),
            quantity: job.quantity,
            priority: job.priority,
            not_before_ms: None,
            deadline_ms: None,
        };
        let reply = self.submit(spec, now);
        if let Reply::JobAccepted(new) = &reply {
            tracing::info!(job = %id, retry = %new, "job retried");
        }
        reply
    }

    pub(super) fn cancel(&mut self, id: &JobId, now: TimestampMs, out: &mut Vec<Outbound>) -> Reply {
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
    /// Puts a held job back in the queue (robot lost, assignment timed out).
    pub(super) fn requeue(&mut self, id: &JobId, why: &str, now: TimestampMs) {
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
    /// The record `report` may change: the robot on whose key it came names
    /// itself, holds the job, and reports its current attempt; anything else
    /// is refused or ignored as stale, and counted.
    fn reportable(&self, key_store: &protocol::StoreId, key_robot: &RobotId, report: &JobReport) -> Option<JobRecord> {
        if !self.admits(key_store, key_robot) {
            return None;
        }
        if &report.robot != key_robot {
            self.metrics.refuse(&self.metrics.rejected_messages, key_robot.as_str(), "a report naming another robot", &report.robot);
            return None;
        }
        let Some(record) = self.jobs.get(&report.job).cloned() else {
            self.metrics.refuse(&self.metrics.stale_reports, key_robot.as_str(), "a report for an unknown job", &report.job);
            return None;
        };
        let holder_matches = record.state.robot() == Some(&report.robot);
        if !holder_matches && !record.state.is_terminal() {
            // Reporting on another robot's job.
            self.metrics.refuse(&self.metrics.stale_reports, key_robot.as_str(), "a report on a job the robot does not hold", &report.job);
            return None;
        }
        if record.attempt != report.attempt || record.state.is_terminal() || !holder_matches {
            Metrics::bump(&self.metrics.stale_reports);
            tracing::debug!(job = %report.job, attempt = report.attempt, current = record.attempt, "stale report ignored");
            return None;
        }
        Some(record)
    }

    /// A job report that arrived on `key_robot`'s event key in the store
    /// it is known in (the tests' way in; the link's is [`Fleet::on_report_in`]).
    pub fn on_report(&mut self, key_robot: &RobotId, report: JobReport, now: TimestampMs) {
        let Some(store) = self.robots.get(key_robot).map(|e| e.state.store.clone()) else {
            self.metrics.refuse(&self.metrics.rejected_messages, key_robot.as_str(), "a report from a robot never seen", &report.job);
            return;
        };
        self.on_report_in(&store, key_robot, report, now);
    }

    /// A job report that arrived on `key_store`/`key_robot`'s event key.
    pub fn on_report_in(&mut self, key_store: &protocol::StoreId, key_robot: &RobotId, report: JobReport, now: TimestampMs) {
        let Some(mut record) = self.reportable(key_store, key_robot, &report) else { return };
        // A completion must agree with the placements the robot reported
        // (delivered in order, each acknowledged): one claiming more is
        // refused, and the job stays with its count until the robot's
        // idle state hands it back.
        if let JobEvent::Completed { placed } = &report.event {
            let reported = record.progress.placed.saturating_sub(record.placed_before);
            if *placed > reported {
                let detail = format!("{}: completed with {placed} placed, {reported} reported", report.job);
                self.metrics.refuse(&self.metrics.rejected_messages, key_robot.as_str(), "a completion claiming more than was placed", &detail);
                return;
            }
        }
        let robot = report.robot.clone();
        let attempt = report.attempt;
        let mut release = false;
        match report.event {
            JobEvent::Started { total } => {
                // The outcome is the newest attempt's.
                record.outcome = protocol::JobOutcome::default();
                let before = record.placed_before;
                record.progress = Progress { placed: before, total: before.saturating_add(total) };
                if matches!(record.state, JobState::Assigned { .. }) {
                    record.transition(JobState::Running { robot: robot.clone(), attempt }, now);
                }
            }
            JobEvent::Placed { slot, placed, total } => {
                self.shelf_slot_placed(&record.job, &robot, slot, now);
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
            JobEvent::Audited { empty } => self.shelf_audited(&record.job, &robot, &AuditFindings { empty, ..AuditFindings::default() }, now),
            JobEvent::Inspected(findings) => self.shelf_audited(&record.job, &robot, &findings, now),
            JobEvent::Skipped { slot, reason } => {
                tracing::info!(job = %record.job.id, %robot, row = slot.row, column = slot.column, stack = slot.stack, %reason, "slot skipped");
                if record.outcome.skipped.len() < protocol::job::MAX_SKIPPED {
                    record.outcome.skipped.push(protocol::SkippedSlot { slot, reason });
                }
            }
            JobEvent::Verified { verified } => record.outcome.verified = Some(verified.min(record.progress.placed)),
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
}
