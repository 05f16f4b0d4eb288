//! A typed client of the coordinator's API for operator tools: one Zenoh
//! client session, one method per request, refusals as errors.

use std::time::Duration;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{FleetPrior, FromReply, ImportCounts, ProgramSummary};
use protocol::{JobId, JobPage, JobQuery, JobRecord, JobSpec, ProgramId, RobotId, RobotState, ShelfPage, ShelfProgram, ShelfQuery, StoreId, MAX_JOB_PAGE};

use crate::error::CoordinatorError;

pub struct Client {
    session: zenoh::Session,
    timeout: Duration,
}

impl Client {
    /// Connects to the coordinator at `endpoints` (as the operator of
    /// `credentials` on a secured link); fails after `timeout` if it cannot
    /// be reached.
    pub async fn connect(endpoints: &[String], timeout: Duration, credentials: Option<&fleet_link::Credentials>) -> Result<Self, CoordinatorError> {
        let session = fleet_link::open_client_within(endpoints, timeout, credentials).await?;
        Ok(Client { session, timeout })
    }

    async fn call<T: FromReply>(&self, request: Request) -> Result<T, CoordinatorError> {
        Ok(fleet_link::request::<T>(&self.session, &request, self.timeout).await?)
    }

    pub async fn submit(&self, spec: JobSpec) -> Result<JobId, CoordinatorError> {
        self.call(Request::SubmitJob(spec)).await
    }

    pub async fn job(&self, id: JobId) -> Result<JobRecord, CoordinatorError> {
        self.call(Request::GetJob(id)).await
    }

    /// The jobs matching `filter` (its offset and limit ignored), fetched
    /// page by page.
    pub async fn jobs(&self, filter: JobQuery) -> Result<Vec<JobRecord>, CoordinatorError> {
        let mut all = Vec::new();
        loop {
            let query = JobQuery { offset: all.len() as u32, limit: MAX_JOB_PAGE, ..filter.clone() };
            let page: JobPage = self.call(Request::ListJobs(query)).await?;
            let done = page.jobs.is_empty() || all.len() + page.jobs.len() >= page.total as usize;
            all.extend(page.jobs);
            if done {
                return Ok(all);
            }
        }
    }

    pub async fn cancel(&self, id: JobId) -> Result<(), CoordinatorError> {
        self.call(Request::CancelJob(id)).await
    }

    /// A failed or cancelled job again; the new job's id.
    pub async fn retry(&self, id: JobId) -> Result<JobId, CoordinatorError> {
        self.call(Request::RetryJob(id)).await
    }

    /// Sets a store's layout (its aisles, bays and boards).
    pub async fn put_layout(&self, layout: protocol::StoreLayout) -> Result<protocol::LayoutSummary, CoordinatorError> {
        self.call(Request::PutLayout(layout)).await
    }

    pub async fn layout(&self, store: StoreId) -> Result<protocol::StoreLayout, CoordinatorError> {
        self.call(Request::GetLayout(store)).await
    }

    /// Every store with a layout.
    pub async fn layouts(&self) -> Result<Vec<protocol::LayoutSummary>, CoordinatorError> {
        self.call(Request::ListLayouts).await
    }

    /// Each store the coordinator serves, at a glance.
    pub async fn sites(&self) -> Result<Vec<protocol::SiteSummary>, CoordinatorError> {
        self.call(Request::ListSites).await
    }

    /// What the coordinator's site knows of its chain.
    pub async fn chain(&self) -> Result<protocol::ChainStatus, CoordinatorError> {
        self.call(Request::GetChain).await
    }

    /// One page of shelf locations.
    pub async fn shelves(&self, query: ShelfQuery) -> Result<ShelfPage, CoordinatorError> {
        self.call(Request::ListShelves(query)).await
    }

    /// Audits the shelves on the query's page; the audit jobs queued.
    /// One shelf location's record.
    pub async fn shelf(&self, id: protocol::ShelfId) -> Result<protocol::ShelfRecord, CoordinatorError> {
        self.call(Request::GetShelf(id)).await
    }

    /// A shelf's fill over time.
    pub async fn shelf_history(&self, id: protocol::ShelfId) -> Result<protocol::ShelfHistory, CoordinatorError> {
        self.call(Request::GetShelfHistory(id)).await
    }

    pub async fn scan(&self, query: ShelfQuery) -> Result<Vec<JobId>, CoordinatorError> {
        self.call(Request::Scan(query)).await
    }

    pub async fn robots(&self) -> Result<Vec<RobotState>, CoordinatorError> {
        self.call(Request::ListRobots).await
    }

    pub async fn pause(&self, robot: RobotId, pause: bool) -> Result<(), CoordinatorError> {
        self.call(if pause { Request::PauseRobot(robot) } else { Request::ResumeRobot(robot) }).await
    }

    pub async fn programs(&self) -> Result<Vec<ProgramSummary>, CoordinatorError> {
        self.call(Request::ListPrograms).await
    }

    /// The programs that restock one shelf location, newest first.
    pub async fn programs_at_shelf(&self, store: StoreId, aisle: u16, bay: u16, board: u8) -> Result<Vec<ProgramSummary>, CoordinatorError> {
        self.call(Request::ProgramsAtShelf { store, aisle, bay, board }).await
    }

    pub async fn program(&self, id: ProgramId, version: Option<u32>) -> Result<ShelfProgram, CoordinatorError> {
        self.call(Request::GetProgram { id, version }).await
    }

    /// The robot's reach check of a program version, `None` when it was
    /// not taught on a robot.
    pub async fn reach(&self, program: protocol::ProgramRef) -> Result<Option<protocol::ReachReport>, CoordinatorError> {
        match self.call(Request::GetReach(program)).await {
            Ok(report) => Ok(Some(report)),
            Err(CoordinatorError::Link(fleet_link::LinkError::Refused { kind: protocol::messages::coordinator_to_client::ErrorKind::NotFound, .. })) => {
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    pub async fn program_versions(&self, id: ProgramId) -> Result<Vec<ShelfProgram>, CoordinatorError> {
        self.call(Request::ListProgramVersions(id)).await
    }

    /// Imports programs all or nothing.
    pub async fn import(&self, programs: Vec<ShelfProgram>) -> Result<ImportCounts, CoordinatorError> {
        self.call(Request::ImportPrograms(programs)).await
    }

    pub async fn prior(&self) -> Result<FleetPrior, CoordinatorError> {
        self.call(Request::GetPrior).await
    }

    /// Admin: signs `csr_pem` as `member`'s link certificate.
    pub async fn enroll(&self, member: protocol::Member, csr_pem: String) -> Result<protocol::Enrolment, CoordinatorError> {
        self.call(Request::Enroll { member, csr_pem }).await
    }

    pub async fn revoke(&self, member: protocol::Member) -> Result<(), CoordinatorError> {
        self.call(Request::Revoke(member)).await
    }

    pub async fn credentials(&self) -> Result<Vec<protocol::CredentialRecord>, CoordinatorError> {
        self.call(Request::ListCredentials).await
    }

    pub async fn issue_token(&self, name: protocol::AccessName, role: protocol::Role) -> Result<protocol::IssuedToken, CoordinatorError> {
        self.call(Request::IssueToken { name, role }).await
    }

    pub async fn revoke_token(&self, name: protocol::AccessName) -> Result<(), CoordinatorError> {
        self.call(Request::RevokeToken(name)).await
    }

    pub async fn tokens(&self) -> Result<Vec<protocol::TokenInfo>, CoordinatorError> {
        self.call(Request::ListTokens).await
    }

    pub async fn audit(&self, offset: u64, limit: u32) -> Result<protocol::AuditPage, CoordinatorError> {
        self.call(Request::ListAudit { offset, limit }).await
    }

    /// Has the coordinator write a consistent backup to `dest` (an absolute
    /// path on its host).
    pub async fn backup(&self, dest: String) -> Result<protocol::messages::coordinator_to_client::StoreBackup, CoordinatorError> {
        self.call(Request::BackupStore { dest }).await
    }

    pub async fn close(self) {
        let _ = self.session.close().await;
    }
}
