//! Housekeeping and restart: assignments not started in time are taken
//! back; in-flight jobs nobody claims after the grace period are re-queued.

use protocol::{JobId, JobState, TimestampMs};

use super::Fleet;

impl Fleet {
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
        self.expire_link_waits(now);
        self.scheduled_audits(now);
        self.sample_charts(now);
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
                let claimed = r
                    .state
                    .robot()
                    .and_then(|id| self.robots.get(id))
                    .is_some_and(|e| e.online && e.reported && e.state.current_job.as_ref() == Some(&(r.job.id.clone(), r.attempt)));
                !claimed
            })
            .map(|r| r.job.id.clone())
            .collect();
        for id in orphaned {
            self.requeue(&id, "in flight at restart and not claimed by its robot", now);
        }
    }
}
