//! Robots coming and going: liveliness tokens, periodic states, and what a
//! robot says it does reconciled with what the fleet thinks.

use protocol::messages::coordinator_to_robot::Command;
use protocol::{JobId, Progress, RobotId, RobotState, RobotStatus, StoreId, TimestampMs};

use super::{Fleet, Metrics, Outbound};

/// What the fleet knows of one robot.
pub(super) struct RobotEntry {
    pub(super) state: RobotState,
    pub(super) online: bool,
    /// Set once a state message arrived since the robot came online.
    pub(super) reported: bool,
    pub(super) paused_by_operator: bool,
    /// The job and attempt this robot holds, and since when.
    pub(super) holding: Option<(JobId, u32, TimestampMs)>,
    /// The battery level last sent to the live feed.
    pub(super) shown_battery: f32,
    /// Since when the robot has been expected back after the coordinator
    /// reopened the link (`None`: not expected).
    pub(super) awaiting_link: Option<TimestampMs>,
    /// When the robot was last sent to charge (resent if it stays idle).
    pub(super) charge_sent: Option<TimestampMs>,
    /// When the robot was last told to pause or resume (repeated while its
    /// state disagrees with the operator's wish).
    pub(super) pause_sent: Option<TimestampMs>,
}

impl RobotEntry {
    /// A robot known by its last `state`, offline until its liveliness
    /// token is seen.
    pub(super) fn offline(mut state: RobotState) -> Self {
        state.status = RobotStatus::Offline;
        RobotEntry {
            state,
            online: false,
            reported: false,
            paused_by_operator: false,
            holding: None,
            shown_battery: -1.0,
            awaiting_link: None,
            charge_sent: None,
            pause_sent: None,
        }
    }
}

/// How long a command that should have changed a robot's state is given
/// before it is sent again (commands can be dropped on the way: see the
/// coordinator's command queues).
pub const COMMAND_RESEND_MS: u64 = 10_000;

/// Most a robot's state sequence number may grow between two states it
/// delivers (a day at 10 Hz); it starts again at each new session.
pub const MAX_SEQ_JUMP: u64 = 864_000;
/// How far ahead of the coordinator's clock a robot's may be.
pub const MAX_CLOCK_AHEAD_MS: u64 = 5 * 60_000;

impl Fleet {
    /// From now on, only `robots` are admitted (a secured link's enrolled
    /// robots).
    pub fn admit_only(&mut self, robots: impl IntoIterator<Item = (RobotId, StoreId)>) {
        self.admitted = Some(robots.into_iter().collect());
    }

    /// A robot enrolled (`true`) or revoked (`false`); a revoked robot goes
    /// offline at once and its job is re-queued.
    pub fn set_admitted(&mut self, store: &StoreId, robot: &RobotId, admitted: bool, now: TimestampMs) {
        let Some(set) = self.admitted.as_mut() else { return };
        if admitted {
            set.insert(robot.clone(), store.clone());
        } else {
            set.remove(robot);
            self.on_liveliness(store.clone(), robot.clone(), false, now);
        }
    }

    /// Whether `robot` may speak in `store`: on a secured link it holds a
    /// valid credential naming that store; on any link, no robot of that
    /// id is online in another store (a robot id is one robot). A refusal
    /// is counted.
    pub(super) fn admits(&self, store: &StoreId, robot: &RobotId) -> bool {
        // Named only when refused: this runs for every state of the fleet.
        let peer = || format!("{store}/{robot}");
        match self.admitted.as_ref().map(|set| set.get(robot)) {
            Some(None) => {
                self.metrics.refuse(&self.metrics.rejected_messages, &peer(), "a robot without a valid credential", &"");
                return false;
            }
            Some(Some(enrolled)) if enrolled != store => {
                self.metrics.refuse(&self.metrics.rejected_messages, &peer(), "a robot speaking for another store than its credential's", enrolled);
                return false;
            }
            _ => {}
        }
        if !self.serves(store) {
            self.metrics.refuse(&self.metrics.rejected_messages, &peer(), "a robot of another store than this site's", &"");
            return false;
        }
        if let Some(entry) = self.robots.get(robot).filter(|e| e.online && &e.state.store != store) {
            self.metrics.refuse(&self.metrics.rejected_messages, &peer(), "a robot id already online in another store", &entry.state.store);
            return false;
        }
        true
    }

    /// A robot's liveliness token appeared or disappeared.
    pub fn on_liveliness(&mut self, store: StoreId, robot: RobotId, alive: bool, now: TimestampMs) {
        if alive && !self.admits(&store, &robot) {
            return;
        }
        // The token of a robot in another store than the one known online
        // (an impostor's, refused above) does not take the real one offline.
        if !alive && self.robots.get(&robot).is_some_and(|e| e.online && e.state.store != store) {
            return;
        }
        if alive && !self.robots.contains_key(&robot) && self.robots.len() >= self.rules.max_robots {
            let detail = format!("{} robots", self.robots.len());
            self.metrics.refuse(&self.metrics.rejected_messages, "(new robots)", "the robot registry is full (max_robots)", &detail);
            return;
        }
        if !alive && !self.robots.contains_key(&robot) {
            return; // never admitted: nothing to take offline
        }
        let entry = self.robots.entry(robot.clone()).or_insert_with(|| {
            RobotEntry::offline(RobotState {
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
            })
        });
        if alive {
            tracing::info!(%robot, %store, "robot online");
            entry.awaiting_link = None;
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
        if let Err(e) = self.storage.put_robot(&state) {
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
        if !self.admits(key_store, key_robot) {
            return Vec::new();
        }
        if &state.robot != key_robot || &state.store != key_store {
            let payload = format!("{}/{}", state.store, state.robot);
            self.metrics.refuse(&self.metrics.rejected_messages, &format!("{key_store}/{key_robot}"), "a state naming another robot", &payload);
            return Vec::new();
        }
        // A robot exists once its liveliness token is seen: a state alone
        // (a made-up id, a flood) adds nothing to the registry or the store.
        let Some(entry) = self.robots.get_mut(key_robot).filter(|e| e.online) else {
            self.metrics.refuse(&self.metrics.rejected_messages, "(robots without a liveliness token)", "a state from a robot that is not online", &key_robot);
            return Vec::new();
        };
        let mut out = Vec::new();
        entry.awaiting_link = None;
        if entry.reported && state.seq <= entry.state.seq {
            return out; // late or duplicate
        }
        // A sequence number far ahead would make every later state look
        // late; a clock far ahead would date what the robot says.
        if entry.reported && state.seq - entry.state.seq > MAX_SEQ_JUMP {
            let detail = format!("seq {} after {}", state.seq, entry.state.seq);
            self.metrics.refuse(&self.metrics.rejected_messages, key_robot.as_str(), "a state whose sequence number jumps ahead", &detail);
            return out;
        }
        if state.at_ms > now.saturating_add(MAX_CLOCK_AHEAD_MS) {
            let detail = format!("its clock {} ms ahead of the coordinator's", state.at_ms - now);
            self.metrics.refuse(&self.metrics.rejected_messages, key_robot.as_str(), "a state from a clock too far ahead", &detail);
            return out;
        }
        let changed = entry.state.status != state.status || entry.state.current_job != state.current_job || !entry.reported;
        // The live feed carries what a person can see change: not the
        // sequence number, nor battery noise below one percent.
        let visible =
            changed || entry.state.progress != state.progress || entry.state.aisle != state.aisle || (entry.shown_battery - state.battery).abs() >= 0.01;
        if visible {
            entry.shown_battery = state.battery;
            self.changes.robots.insert(state.robot.clone());
        }
        entry.state = state;
        entry.online = true;
        entry.reported = true;
        if changed {
            if let Err(e) = self.storage.put_robot(&entry.state) {
                tracing::error!(robot = %entry.state.robot, error = %e, "cannot persist robot state");
            }
        }
        // Reconcile what the robot says it is doing with what we think; in
        // the common case (it does what it holds, and its pause state is
        // ours) nothing is cloned, since this runs for every state.
        let agrees = match (&entry.holding, &entry.state.current_job) {
            (None, None) => true,
            (Some((job, attempt, _)), Some((claimed, claimed_attempt))) => job == claimed && attempt == claimed_attempt,
            _ => false,
        };
        let pause_agrees = entry.paused_by_operator == (entry.state.status == RobotStatus::Paused);
        if agrees && pause_agrees {
            return out;
        }
        let claimed = entry.state.current_job.clone();
        let held = entry.holding.clone();
        let robot = entry.state.robot.clone();
        let store = entry.state.store.clone();
        match (&held, &claimed) {
            (Some((job, attempt, since)), None) if now.saturating_sub(*since) > self.rules.restart_grace_ms.max(fleet_link::DEFAULT_LEASE_MS) => {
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
                    out.push(Outbound { store: store.clone(), robot: robot.clone(), command: Command::Cancel { job: job.clone(), attempt: *attempt } });
                }
            }
            _ => {}
        }
        // A pause or resume that did not arrive (its queue was full, the
        // link was reopened, the agent restarted) is given again.
        if let Some(entry) = self.robots.get_mut(&robot) {
            let paused = entry.state.status == RobotStatus::Paused;
            if entry.paused_by_operator != paused && entry.pause_sent.is_none_or(|t| now.saturating_sub(t) >= COMMAND_RESEND_MS) {
                entry.pause_sent = Some(now);
                let command = if entry.paused_by_operator { Command::Pause } else { Command::Resume };
                out.push(Outbound { store, robot, command });
            }
        }
        out
    }

    /// The coordinator reopened the link: every online robot reconnects on
    /// its own; one not back within the restart grace is lost.
    pub fn link_restarted(&mut self, now: TimestampMs) {
        for entry in self.robots.values_mut().filter(|e| e.online) {
            entry.awaiting_link = Some(now);
        }
    }

    /// Robots expected back after a link restart that did not come back in
    /// time go offline (their jobs are re-queued).
    pub(super) fn expire_link_waits(&mut self, now: TimestampMs) {
        let grace = self.rules.restart_grace_ms;
        let lost: Vec<(StoreId, RobotId)> = self
            .robots
            .values()
            .filter(|e| e.awaiting_link.is_some_and(|since| now.saturating_sub(since) > grace))
            .map(|e| (e.state.store.clone(), e.state.robot.clone()))
            .collect();
        for (store, robot) in lost {
            tracing::warn!(%robot, "robot did not come back after the link was reopened");
            self.on_liveliness(store, robot, false, now);
        }
    }
}
