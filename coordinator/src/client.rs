//! A typed client of the coordinator's API for operator tools: one Zenoh
//! client session, one method per request, refusals as errors.

use std::time::Duration;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{FleetPrior, ProgramSummary, Reply};
use protocol::{JobId, JobRecord, JobSpec, ProgramId, ProgramRef, RobotId, RobotState, ShelfProgram};
use robot_agent::{transport, AgentError};

use crate::error::CoordinatorError;

pub struct Client {
    session: zenoh::Session,
    timeout: Duration,
}

fn unexpected(reply: Reply) -> CoordinatorError {
    CoordinatorError::Agent(AgentError::BadReply(format!("unexpected reply {reply:?}")))
}

impl Client {
    /// Connects to the coordinator at `endpoints`; fails after `timeout`
    /// if it cannot be reached.
    pub async fn connect(endpoints: &[String], timeout: Duration) -> Result<Self, CoordinatorError> {
        let session = tokio::time::timeout(timeout + Duration::from_secs(1), transport::open_client_within(endpoints, timeout))
            .await
            .map_err(|_| CoordinatorError::Zenoh(format!("no coordinator reachable at {} within {timeout:?}", endpoints.join(", "))))??;
        Ok(Client { session, timeout })
    }

    async fn call(&self, request: Request) -> Result<Reply, CoordinatorError> {
        Ok(transport::request(&self.session, &request, self.timeout).await?)
    }

    pub async fn submit(&self, spec: JobSpec) -> Result<JobId, CoordinatorError> {
        match self.call(Request::SubmitJob(spec)).await? {
            Reply::JobAccepted(id) => Ok(id),
            other => Err(unexpected(other)),
        }
    }

    pub async fn job(&self, id: JobId) -> Result<JobRecord, CoordinatorError> {
        match self.call(Request::GetJob(id)).await? {
            Reply::Job(record) => Ok(record),
            other => Err(unexpected(other)),
        }
    }

    /// Every job, fetched page by page.
    pub async fn jobs(&self) -> Result<Vec<JobRecord>, CoordinatorError> {
        let mut all = Vec::new();
        loop {
            match self.call(Request::ListJobs { offset: all.len() as u32, limit: 500 }).await? {
                Reply::Jobs { total, jobs } => {
                    let done = jobs.is_empty() || all.len() + jobs.len() >= total as usize;
                    all.extend(jobs);
                    if done {
                        return Ok(all);
                    }
                }
                other => return Err(unexpected(other)),
            }
        }
    }

    pub async fn cancel(&self, id: JobId) -> Result<(), CoordinatorError> {
        match self.call(Request::CancelJob(id)).await? {
            Reply::Done => Ok(()),
            other => Err(unexpected(other)),
        }
    }

    pub async fn robots(&self) -> Result<Vec<RobotState>, CoordinatorError> {
        match self.call(Request::ListRobots).await? {
            Reply::Robots(robots) => Ok(robots),
            other => Err(unexpected(other)),
        }
    }

    pub async fn pause(&self, robot: RobotId, pause: bool) -> Result<(), CoordinatorError> {
        let request = if pause { Request::PauseRobot(robot) } else { Request::ResumeRobot(robot) };
        match self.call(request).await? {
            Reply::Done => Ok(()),
            other => Err(unexpected(other)),
        }
    }

    pub async fn programs(&self) -> Result<Vec<ProgramSummary>, CoordinatorError> {
        match self.call(Request::ListPrograms).await? {
            Reply::Programs(list) => Ok(list),
            other => Err(unexpected(other)),
        }
    }

    /// The programs that restock one shelf location, newest first.
    pub async fn programs_at_shelf(&self, store: protocol::StoreId, aisle: u16, bay: u16, board: u8) -> Result<Vec<ProgramSummary>, CoordinatorError> {
        match self.call(Request::ProgramsAtShelf { store, aisle, bay, board }).await? {
            Reply::Programs(list) => Ok(list),
            other => Err(unexpected(other)),
        }
    }

    pub async fn program(&self, id: ProgramId, version: Option<u32>) -> Result<ShelfProgram, CoordinatorError> {
        match self.call(Request::GetProgram { id, version }).await? {
            Reply::Program(p) => Ok(p),
            other => Err(unexpected(other)),
        }
    }

    pub async fn program_versions(&self, id: ProgramId) -> Result<Vec<ShelfProgram>, CoordinatorError> {
        match self.call(Request::ListProgramVersions(id)).await? {
            Reply::ProgramVersions(list) => Ok(list),
            other => Err(unexpected(other)),
        }
    }

    pub async fn upload(&self, program: ShelfProgram) -> Result<ProgramRef, CoordinatorError> {
        match self.call(Request::UploadProgram(program)).await? {
            Reply::ProgramStored(r) => Ok(r),
            other => Err(unexpected(other)),
        }
    }

    /// Imports programs all or nothing; returns (stored, unchanged).
    pub async fn import(&self, programs: Vec<ShelfProgram>) -> Result<(u32, u32), CoordinatorError> {
        match self.call(Request::ImportPrograms(programs)).await? {
            Reply::Imported { stored, unchanged } => Ok((stored, unchanged)),
            other => Err(unexpected(other)),
        }
    }

    pub async fn prior(&self) -> Result<FleetPrior, CoordinatorError> {
        match self.call(Request::GetPrior).await? {
            Reply::Prior(p) => Ok(p),
            other => Err(unexpected(other)),
        }
    }

    pub async fn close(self) {
        let _ = self.session.close().await;
    }
}
