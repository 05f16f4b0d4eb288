//! Shelf locations as first-class state: a record per (store, aisle, bay,
//! board) with its program, goal slots, the slots known filled and the open
//! job restocking it, kept in step with the jobs.
//!
//! Every job change passes through [`Fleet::save`], which calls
//! [`Fleet::track_shelf`] first: a new job makes (or re-programs) its
//! shelf, a completed fill job fills every slot, a job's end frees the
//! shelf. A robot's `Placed` report fills one slot. Shelf writes are not
//! flushed on their own; the job write that follows makes both durable.

use protocol::messages::robot_to_coordinator::{AuditFindings, SlotIndex};
use protocol::{
    JobRecord, JobState, JobStateKind, Quantity, RestockJob, RobotId, SeenBy, ShelfAttention, ShelfId, ShelfOrder, ShelfPage, ShelfQuery, ShelfRecord,
    TimestampMs, Urgency,
};

use super::Fleet;

/// Priority of restocking jobs that audits queue (0 to 9).
pub const AUDIT_RESTOCK_PRIORITY: u8 = 5;
/// Priority of audit jobs: below restocking, which they only inform.
pub const AUDIT_PRIORITY: u8 = 2;

/// The shelf a job restocks.
pub(super) fn shelf_of(job: &RestockJob) -> ShelfId {
    ShelfId { store: job.store.clone(), aisle: job.shelf.aisle, bay: job.shelf.bay, board: job.shelf.board }
}

impl Fleet {
    /// Loads the shelf records; a store written before shelves were kept
    /// gets them rebuilt from its jobs (in id order).
    pub(super) fn load_shelves(&mut self) -> Result<(), skill_store::StorageError> {
        let stored = self.storage.shelves()?;
        if !stored.is_empty() || self.jobs.is_empty() {
            self.shelves = stored.into_iter().map(|s| (s.id.clone(), s)).collect();
            return Ok(());
        }
        let jobs: Vec<JobRecord> = self.jobs.values().cloned().collect();
        for record in &jobs {
            self.track_shelf(None, record);
            if matches!(record.state, JobState::Completed { .. }) && record.job.quantity == Quantity::Fill {
                continue; // every slot, done above
            }
            // Reports named their slots; the history keeps only counts, so
            // a rebuilt shelf has the first `placed` goal slots filled.
            let placed = usize::from(record.progress.placed);
            let slots = goal_slot_indices(&self.storage, &record.job);
            if let Some(shelf) = self.shelves.get_mut(&shelf_of(&record.job)).filter(|s| s.program == record.job.program) {
                let mut filled = shelf.filled.clone();
                filled.extend(slots.into_iter().take(placed));
                shelf.set_filled(filled);
            }
        }
        for shelf in self.shelves.values() {
            self.storage.put_shelf(shelf)?;
        }
        // Nothing changed for a client that connects after the load.
        self.changes.shelves.clear();
        self.storage.flush()?;
        tracing::info!(shelves = self.shelves.len(), "shelf records rebuilt from the jobs");
        Ok(())
    }

    pub fn shelf(&self, id: &ShelfId) -> Option<&ShelfRecord> {
        self.shelves.get(id)
    }

    /// Scans the stores whose audit period (`audit_every_min_by_store`) has
    /// passed since their last scheduled audit (or the start).
    pub(super) fn scheduled_audits(&mut self, now: TimestampMs) {
        let due: Vec<String> = self
            .rules
            .audit_every_min_by_store
            .iter()
            .filter(|(store, minutes)| now.saturating_sub(*self.audited_at.get(*store).unwrap_or(&self.started_ms)) >= *minutes * 60_000)
            .map(|(store, _)| store.clone())
            .collect();
        for store in due {
            self.audited_at.insert(store.clone(), now);
            let Ok(id) = protocol::StoreId::new(store.clone()) else {
                tracing::warn!(%store, "audit_every_min_by_store names an invalid store");
                continue;
            };
            // One page of the store's shelves per period; a larger store
            // is covered over the next periods.
            let page = self.list_shelves(&ShelfQuery { store: Some(id), limit: protocol::MAX_SHELF_PAGE, ..Default::default() });
            if page.shelves.is_empty() {
                continue;
            }
            let offset = self.scheduled_offset(&store, page.total);
            let query = ShelfQuery { store: page.shelves.first().map(|s| s.id.store.clone()), offset, limit: protocol::MAX_SHELF_PAGE, ..Default::default() };
            match self.scan(&query, now) {
                protocol::messages::coordinator_to_client::Reply::Queued(jobs) => tracing::info!(%store, audits = jobs.len(), "scheduled audit"),
                other => tracing::warn!(%store, reply = ?other, "scheduled audit not queued"),
            }
        }
    }

    /// Where the store's next scheduled page of shelves starts.
    fn scheduled_offset(&mut self, store: &str, total: u32) -> u32 {
        let offset = self.audit_offset.get(store).copied().filter(|&o| o < total).unwrap_or(0);
        let next = if offset + protocol::MAX_SHELF_PAGE >= total { 0 } else { offset + protocol::MAX_SHELF_PAGE };
        self.audit_offset.insert(store.to_string(), next);
        offset
    }

    /// Queues an audit job for each known shelf on `query`'s page.
    pub(super) fn scan(&mut self, query: &ShelfQuery, now: TimestampMs) -> protocol::messages::coordinator_to_client::Reply {
        use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
        let page = self.list_shelves(query);
        let (inside, outside): (Vec<ShelfRecord>, Vec<ShelfRecord>) = page.shelves.into_iter().partition(|s| self.in_layout(&s.id));
        if !outside.is_empty() {
            tracing::info!(shelves = outside.len(), "scan skips shelves outside their store's layout");
        }
        if inside.is_empty() {
            return super::error(ErrorKind::NotFound, "no known shelf of a store's layout matches: shelves become known when a job restocks them");
        }
        let mut queued = Vec::new();
        for shelf in inside {
            let spec = protocol::JobSpec {
                store: shelf.id.store.clone(),
                shelf: protocol::ShelfLocation { aisle: shelf.id.aisle, bay: shelf.id.bay, board: shelf.id.board, geometry: shelf.geometry },
                program: shelf.program.id.clone(),
                program_version: Some(shelf.program.version),
                quantity: Quantity::Audit,
                priority: AUDIT_PRIORITY,
                not_before_ms: None,
                deadline_ms: None,
            };
            match self.submit(spec, now) {
                Reply::JobAccepted(id) => queued.push(id),
                other => return other,
            }
        }
        tracing::info!(audits = queued.len(), "scan queued");
        Reply::Queued(queued)
    }

    /// The shelves matching `query`, one page, in location order or by
    /// urgency (what needs someone first, then the emptiest), each with
    /// its urgency.
    pub(super) fn list_shelves(&self, query: &ShelfQuery) -> ShelfPage {
        let (offset, limit) = (query.offset as usize, query.limit as usize);
        let matching = self.shelves.values().filter(|s| query.matches(s));
        let (total, shelves): (usize, Vec<ShelfRecord>) = match query.order {
            ShelfOrder::Location => {
                let mut total = 0;
                let mut page = Vec::new();
                for shelf in matching {
                    if total >= offset && page.len() < limit {
                        page.push(shelf.clone());
                    }
                    total += 1;
                }
                (total, page)
            }
            ShelfOrder::Urgency => {
                let mut ranked: Vec<(Urgency, f32, &ShelfRecord)> = matching.map(|s| (self.attention(s).urgency, s.fill_ratio, s)).collect();
                ranked.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.id.cmp(&b.2.id)));
                (ranked.len(), ranked.into_iter().skip(offset).take(limit).map(|(_, _, s)| s.clone()).collect())
            }
        };
        let attention = shelves.iter().map(|s| self.attention(s)).collect();
        ShelfPage { total: total as u32, offset: query.offset, shelves, attention }
    }

    /// How much `shelf` needs someone: its fill against its store's
    /// `restock_below`, an open job, the last audit's findings.
    pub(super) fn attention(&self, shelf: &ShelfRecord) -> ShelfAttention {
        let threshold = self.rules.restock_below_in(&shelf.id.store);
        let full = format!("{:.0} % full", shelf.fill_ratio * 100.0);
        if shelf.fill_ratio < threshold {
            let below = format!("{full}, below the store's {:.0} %", threshold * 100.0);
            return match &shelf.active_job {
                Some(job) => ShelfAttention { urgency: Urgency::Restocking, reason: format!("{below}; {job} is restocking it") },
                None => ShelfAttention { urgency: Urgency::Restock, reason: format!("{below}, and no job is open") },
            };
        }
        let mut found = Vec::new();
        if !shelf.off_slot.is_empty() {
            found.push(format!("{} item(s) off their slots", shelf.off_slot.len()));
        }
        if !shelf.label_turned.is_empty() {
            found.push(format!("{} item(s) with the label turned away", shelf.label_turned.len()));
        }
        if shelf.foreign > 0 {
            found.push(format!("{} object(s) that are not {}", shelf.foreign, shelf.product));
        }
        if found.is_empty() {
            return ShelfAttention { urgency: Urgency::Ok, reason: full };
        }
        ShelfAttention { urgency: Urgency::Check, reason: format!("{full}; the last audit found {}", found.join(" and ")) }
    }

    /// Keeps the job's shelf in step with a job change (from state `old`,
    /// `None` for a new job, to `new`) and writes it when it changed.
    pub(super) fn track_shelf(&mut self, old: Option<JobStateKind>, new: &JobRecord) {
        let id = shelf_of(&new.job);
        let at = new.history.last().map_or(0, |t| t.at_ms);
        let mut changed = false;
        if old.is_none() {
            changed |= self.shelf_for_job(&new.job, at);
        }
        let ended_now = new.state.is_terminal() && old.is_none_or(|o| !o.is_terminal());
        if let Some(shelf) = self.shelves.get_mut(&id).filter(|_| ended_now) {
            let was_open = shelf.active_job.as_ref() == Some(&new.job.id);
            if was_open {
                shelf.active_job = None;
                changed = true;
            }
            // A shelf this job made (or re-programmed), cancelled before
            // anything was seen there, goes back to what it was: nothing
            // (later scans would audit a shelf nobody stocks) or the
            // record it replaced.
            let unseen = shelf.seen_by.is_none() && shelf.filled.is_empty() && shelf.active_job.is_none();
            let made = self.shelf_before_job.get(&id).filter(|(job, _)| *job == new.job.id).is_some();
            if made {
                let (_, before) = self.shelf_before_job.remove(&id).expect("checked above");
                if was_open && unseen && matches!(new.state, JobState::Cancelled { .. }) {
                    match before {
                        None => self.forget_shelf(&id),
                        Some(record) => {
                            tracing::info!(shelf = %id, "shelf record restored: the job that re-programmed it was cancelled before anything was seen there");
                            self.shelves.insert(id.clone(), record);
                            self.write_shelf(&id);
                        }
                    }
                    return;
                }
            }
            let Some(shelf) = self.shelves.get_mut(&id) else { return };
            // A completed fill job filled every empty slot, unless its own
            // final look said what stands there (that look is the record).
            let looked = matches!(&shelf.seen_by, Some(SeenBy::Audit { job, .. }) if *job == new.job.id);
            if let (JobState::Completed { robot, .. }, Quantity::Fill) = (&new.state, new.job.quantity) {
                if shelf.program == new.job.program && !looked {
                    let all = goal_slot_indices(&self.storage, &new.job);
                    shelf.set_filled(all);
                    shelf.seen_ms = at;
                    shelf.seen_by = Some(SeenBy::Job { job: new.job.id.clone(), robot: robot.clone() });
                    changed = true;
                }
            }
        }
        if changed {
            self.write_shelf(&id);
        }
    }

    /// A robot placed an item of `job` in `slot`.
    pub(super) fn shelf_slot_placed(&mut self, job: &RestockJob, robot: &RobotId, slot: SlotIndex, now: TimestampMs) {
        self.charts.placed(&job.store);
        let id = shelf_of(job);
        let Some(shelf) = self.shelves.get_mut(&id) else { return };
        if shelf.program != job.program {
            return; // the shelf has been re-programmed since
        }
        shelf.fill(slot);
        shelf.seen_ms = now;
        shelf.seen_by = Some(SeenBy::Job { job: job.id.clone(), robot: robot.clone() });
        self.write_shelf(&id);
    }

    /// Makes the job's shelf exist with the job's program and open job;
    /// another program's goal starts the shelf empty. An audit claims
    /// nothing: it checks a known shelf (or starts one) and leaves its
    /// program and open job alone.
    fn shelf_for_job(&mut self, job: &RestockJob, at: TimestampMs) -> bool {
        let id = shelf_of(job);
        let audit = job.quantity == Quantity::Audit;
        if audit && self.shelves.contains_key(&id) {
            return false;
        }
        let reprogrammed = self.shelves.get(&id).is_none_or(|s| s.program != job.program || s.geometry != job.shelf.geometry);
        if reprogrammed && !audit {
            // Kept until the job ends, to undo if it is cancelled unseen.
            self.shelf_before_job.insert(id.clone(), (job.id.clone(), self.shelves.get(&id).cloned()));
        }
        if reprogrammed {
            let slots = goal_slot_indices(&self.storage, job);
            let product = self.storage.program(&job.program.id, job.program.version).ok().flatten().map(|p| p.product.name).unwrap_or_default();
            let kept: Vec<SlotIndex> = match self.shelves.get(&id) {
                // A new version of the same goal keeps what stands there.
                Some(old) if old.program.id == job.program.id && usize::from(old.slots) == slots.len() && old.geometry == job.shelf.geometry => {
                    old.filled.clone()
                }
                _ => Vec::new(),
            };
            let mut shelf = ShelfRecord {
                id: id.clone(),
                geometry: job.shelf.geometry,
                program: job.program.clone(),
                product,
                slots: slots.len() as u16,
                filled: Vec::new(),
                fill_ratio: 0.0,
                seen_ms: at,
                seen_by: None,
                active_job: None,
                hidden: Vec::new(),
                off_slot: Vec::new(),
                foreign: 0,
                label_turned: Vec::new(),
            };
            shelf.set_filled(kept);
            self.shelves.insert(id.clone(), shelf);
        }
        let shelf = self.shelves.get_mut(&id).expect("inserted above");
        if !audit {
            shelf.active_job = Some(job.id.clone());
        }
        true
    }

    /// An audit of `job`'s shelf found `empty` goal slots: the shelf's
    /// contents are what the robot saw, and a shelf below its store's
    /// `restock_below` gets a fill job, unless one is open already.
    /// A robot's audit of `job`'s shelf: the record becomes what it saw
    /// (goal slots seen empty or hidden are not counted filled; items off
    /// their slot are, as they need straightening, not a refill), and a
    /// shelf below the store's threshold gets a restocking job.
    pub(super) fn shelf_audited(&mut self, job: &RestockJob, robot: &RobotId, findings: &AuditFindings, now: TimestampMs) {
        let empty = &findings.empty;
        let id = shelf_of(job);
        let Some(shelf) = self.shelves.get_mut(&id) else { return };
        if shelf.program != job.program {
            return; // re-programmed since the audit was sent
        }
        let all = goal_slot_indices(&self.storage, job);
        let slots = all.len();
        shelf.set_filled(all.into_iter().filter(|s| !empty.contains(s) && !findings.hidden.contains(s)).collect());
        let filled = shelf.filled.len();
        let bounded = |v: &Vec<SlotIndex>| v.iter().take(protocol::shelf::MAX_SHELF_SLOTS).copied().collect::<Vec<_>>();
        shelf.hidden = bounded(&findings.hidden);
        shelf.off_slot = bounded(&findings.off_slot);
        shelf.foreign = findings.foreign;
        shelf.label_turned = bounded(&findings.label_turned);
        if findings.foreign > 0 || !findings.off_slot.is_empty() || !findings.label_turned.is_empty() {
            let (off_slot, label_turned) = (findings.off_slot.len(), findings.label_turned.len());
            tracing::info!(shelf = %id, foreign = findings.foreign, off_slot, label_turned, "audit found the shelf untidy");
        }
        shelf.seen_ms = now;
        shelf.seen_by = Some(SeenBy::Audit { job: job.id.clone(), robot: robot.clone() });
        let (ratio, open) = (shelf.fill_ratio, shelf.active_job.clone());
        crate::fleet::Metrics::bump(&self.metrics.audits);
        self.write_shelf(&id);
        let threshold = self.rules.restock_below_in(&job.store);
        if ratio >= threshold || open.is_some() {
            return;
        }
        let spec = protocol::JobSpec {
            store: job.store.clone(),
            shelf: job.shelf.clone(),
            program: job.program.id.clone(),
            program_version: Some(job.program.version),
            quantity: Quantity::Fill,
            priority: AUDIT_RESTOCK_PRIORITY,
            not_before_ms: None,
            deadline_ms: None,
        };
        match self.submit(spec, now) {
            protocol::messages::coordinator_to_client::Reply::JobAccepted(restock) => {
                crate::fleet::Metrics::bump(&self.metrics.jobs_from_audits);
                tracing::info!(shelf = %id, audit = %job.id, job = %restock, fill = ratio, threshold, "audit found the shelf low; restocking");
                if let Some(mut record) = self.jobs.get(&restock).cloned() {
                    let cause = protocol::JobCause::Audit {
                        audit: job.id.clone(),
                        robot: robot.clone(),
                        seen_ms: now,
                        filled: u16::try_from(filled).unwrap_or(u16::MAX),
                        slots: u16::try_from(slots).unwrap_or(u16::MAX),
                        threshold_pct: (threshold * 100.0).round().clamp(0.0, 100.0) as u8,
                    };
                    record.waiting = Some(cause.to_string());
                    record.cause = Some(cause);
                    if let Err(e) = self.save(record) {
                        tracing::error!(job = %restock, error = %e, "cannot persist the audit's note");
                    }
                }
            }
            other => tracing::error!(shelf = %id, audit = %job.id, reply = ?other, "cannot queue the restocking an audit asked for"),
        }
    }

    fn forget_shelf(&mut self, id: &ShelfId) {
        self.shelves.remove(id);
        self.changes.shelves.insert(id.clone());
        if let Err(e) = self.storage.remove_shelf(id) {
            tracing::error!(shelf = %id, error = %e, "cannot forget a shelf record");
        }
        tracing::info!(shelf = %id, "shelf record forgotten: its only job was cancelled before anything was seen there");
    }

    fn write_shelf(&mut self, id: &ShelfId) {
        let Some(shelf) = self.shelves.get(id) else { return };
        self.changes.shelves.insert(id.clone());
        if let Err(e) = self.storage.put_shelf(shelf) {
            tracing::error!(shelf = %id, error = %e, "cannot persist a shelf record");
        }
        self.record_fill(shelf);
    }
}

/// The grid indices of the job's goal slots, in fill order (empty when the
/// program is gone or does not fit, which intake rules out).
fn goal_slot_indices(storage: &std::sync::Arc<dyn skill_store::Storage>, job: &RestockJob) -> Vec<SlotIndex> {
    let Ok(Some(program)) = storage.program(&job.program.id, job.program.version) else { return Vec::new() };
    match program.goal.slots(&program.product, &job.shelf.geometry) {
        Ok(slots) => slots.into_iter().map(|s| SlotIndex { row: s.row, column: s.column, stack: s.stack }).collect(),
        Err(_) => Vec::new(),
    }
}
