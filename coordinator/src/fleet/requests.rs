//! Request routing: one API request to the rule that answers it.

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, ProgramSummary, Reply, StoreBackup};
use protocol::messages::coordinator_to_robot::Command;
use protocol::{JobPage, JobQuery, JobRecord, TimestampMs};

use super::{error, store_error, Fleet, Outbound};

impl Fleet {
    /// Answers one API request.
    pub fn handle_request(&mut self, request: Request, now: TimestampMs) -> (Reply, Vec<Outbound>) {
        if let Some(reason) = self.outside_site(&request) {
            return (error(ErrorKind::BadRequest, reason), Vec::new());
        }
        let mut out = Vec::new();
        let reply = match request {
            Request::UploadProgram(program) => match self.library_refusal([&program]) {
                Some(refused) => refused,
                None => match self.storage.put_program(&program) {
                    Ok(()) => {
                        tracing::info!(program = %program.reference(), "program stored");
                        self.note_stored(&program);
                        if let Err(e) = self.relearn_prior() {
                            tracing::error!(error = %e, "cannot relearn the prior");
                        }
                        Reply::ProgramStored(program.reference())
                    }
                    Err(e) => store_error(e),
                },
            },
            Request::ListProgramVersions(id) => match self.storage.program_versions(&id) {
                Ok(list) if list.is_empty() => error(ErrorKind::NotFound, format!("no program {id}")),
                Ok(list) => Reply::ProgramVersions(list),
                Err(e) => store_error(e),
            },
            Request::ImportPrograms(programs) => self.import(programs),
            Request::ProgramsAtShelf { store, aisle, bay, board } => self.programs_at_shelf(&store, aisle, bay, board),
            Request::GetPrior => Reply::Prior(self.prior.clone()),
            Request::StoreTaught(taught) => self.store_taught(taught, now),
            Request::GetReach(program) => match self.storage.reach(&program) {
                Ok(Some(report)) => Reply::Reach(report),
                Ok(None) => error(ErrorKind::NotFound, format!("program {program} was not checked on a robot when it was taught")),
                Err(e) => store_error(e),
            },
            // The server's security answers these before the fleet sees them.
            Request::Enroll { .. }
            | Request::Revoke(_)
            | Request::ListCredentials
            | Request::IssueToken { .. }
            | Request::RevokeToken(_)
            | Request::ListTokens
            | Request::ListAudit { .. } => error(ErrorKind::BadRequest, "an access request reached the fleet"),
            Request::GetProgram { id, version } => {
                let found = match version {
                    Some(v) => self.storage.program(&id, v),
                    None => self.storage.latest_program(&id),
                };
                match found {
                    Ok(Some(p)) => Reply::Program(p),
                    Ok(None) => error(ErrorKind::NotFound, format!("no program {id}{}", version.map(|v| format!(" version {v}")).unwrap_or_default())),
                    Err(e) => store_error(e),
                }
            }
            Request::ListPrograms => match self.storage.latest_programs() {
                Ok(list) => Reply::Programs(
                    list.into_iter().map(|p| ProgramSummary { id: p.id, latest_version: p.version, product: p.product.name, goal: p.goal }).collect(),
                ),
                Err(e) => store_error(e),
            },
            Request::BackupStore { dest } => backup_store(self.storage.as_ref(), &dest),
            Request::ConfirmAttempt { .. } => error(ErrorKind::BadRequest, "only a robot confirms its attempts, on its own key"),
            Request::SubmitJob(spec) => self.submit(spec, now),
            Request::GetJob(id) => match self.jobs.get(&id) {
                Some(r) => Reply::Job(r.clone()),
                None => error(ErrorKind::NotFound, format!("no job {id}")),
            },
            Request::ListJobs(query) => Reply::Jobs(self.list_jobs(&query)),
            Request::ListShelves(query) => Reply::Shelves(self.list_shelves(&query)),
            Request::Scan(query) => self.scan(&query, now),
            Request::GetShelf(id) => match self.shelf(&id) {
                Some(shelf) => Reply::Shelf(shelf.clone()),
                None => error(ErrorKind::NotFound, format!("no shelf {id}: no job has restocked it")),
            },
            Request::CancelJob(id) => self.cancel(&id, now, &mut out),
            Request::RetryJob(id) => self.retry(&id, now),
            Request::PutLayout(layout) => self.put_layout(layout),
            Request::GetLayout(store) => self.get_layout(&store),
            Request::ListLayouts => self.list_layouts(),
            Request::ListSites => Reply::Sites(self.site_summaries_with_peers()),
            Request::GetChain => Reply::Chain(self.chain_status()),
            Request::GetShelfHistory(id) => self.shelf_history(&id),
            Request::GetFleetHistory { store, last } => self.fleet_history(store.as_ref(), last),
            Request::ListRobots => Reply::Robots(self.robot_states()),
            Request::PauseRobot(id) | Request::ResumeRobot(id) if !self.robots.contains_key(&id) => error(ErrorKind::NotFound, format!("no robot {id}")),
            Request::PauseRobot(id) => {
                let entry = self.robots.get_mut(&id).expect("checked above");
                entry.paused_by_operator = true;
                entry.pause_sent = Some(now);
                out.push(Outbound { store: entry.state.store.clone(), robot: id, command: Command::Pause });
                Reply::Done
            }
            Request::ResumeRobot(id) => {
                let entry = self.robots.get_mut(&id).expect("checked above");
                entry.paused_by_operator = false;
                entry.pause_sent = Some(now);
                out.push(Outbound { store: entry.state.store.clone(), robot: id, command: Command::Resume });
                Reply::Done
            }
        };
        (reply, out)
    }

    /// The jobs matching `query`'s filters, one page, newest first (by
    /// id, descending: what an operator looks for is recent). Without
    /// filters, or filtered by state only, the page is read from the table
    /// or the state's index and costs O(offset + limit), whatever the
    /// number of jobs; other filters scan the candidates.
    pub(super) fn list_jobs(&self, query: &JobQuery) -> JobPage {
        let by_state_only = query.store.is_none() && query.aisle.is_none() && query.bay.is_none() && query.board.is_none();
        if by_state_only {
            let (total, page): (usize, Vec<JobRecord>) = match query.state {
                None => (self.jobs.len(), self.jobs.values().rev().skip(query.offset as usize).take(query.limit as usize).cloned().collect()),
                Some(kind) => (
                    self.index.count(kind),
                    self.index.ids(kind).rev().skip(query.offset as usize).take(query.limit as usize).filter_map(|id| self.jobs.get(id)).cloned().collect(),
                ),
            };
            return JobPage { total: total as u32, offset: query.offset, jobs: page };
        }
        let candidates: Box<dyn Iterator<Item = &JobRecord>> = match query.state {
            Some(kind) => Box::new(self.index.ids(kind).rev().filter_map(|id| self.jobs.get(id))),
            None => Box::new(self.jobs.values().rev()),
        };
        let mut total = 0u32;
        let mut jobs = Vec::new();
        for record in candidates.filter(|r| query.matches(r)) {
            if total >= query.offset && jobs.len() < query.limit as usize {
                jobs.push(record.clone());
            }
            total += 1;
        }
        JobPage { total, offset: query.offset, jobs }
    }
}

/// Backs the store up to `dest`. The coordinator runs it beside its loop
/// (it reads every record); acknowledged writes wait only while records
/// are copied.
pub fn backup_store(storage: &dyn skill_store::Storage, dest: &str) -> Reply {
    match storage.backup(std::path::Path::new(dest)) {
        Ok(b) => {
            tracing::info!(path = %b.path, generation = b.generation, records = b.records, "store backed up");
            Reply::BackedUp(StoreBackup { path: b.path, generation: b.generation, records: b.records, bytes: b.bytes })
        }
        Err(e) => store_error(e),
    }
}
