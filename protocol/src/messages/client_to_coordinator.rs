//! Requests to the coordinator's API queryable, from agents (programs) and
//! from operator tools (jobs, robots).

use crate::ids::{JobId, ProgramId, RobotId, StoreId};
use crate::job::{JobQuery, JobSpec};
use crate::program::ShelfProgram;
use crate::validate::{Validate, ValidationError};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Request {
    /// Store a new program version; its `version` must be the next one.
    UploadProgram(ShelfProgram),
    /// One version, or the newest with `version: None`.
    GetProgram {
        id: ProgramId,
        version: Option<u32>,
    },
    ListPrograms,
    SubmitJob(JobSpec),
    GetJob(JobId),
    /// Jobs matching the query's filters, one page.
    ListJobs(JobQuery),
    CancelJob(JobId),
    ListRobots,
    PauseRobot(RobotId),
    ResumeRobot(RobotId),
    /// Every version of one program, oldest first.
    ListProgramVersions(ProgramId),
    /// Store a bundle of programs exported elsewhere: all or nothing.
    /// A version already stored must be identical; new versions must
    /// continue each program's sequence.
    ImportPrograms(Vec<ShelfProgram>),
    /// The fleet's current prior over arrangements.
    GetPrior,
    /// The programs that restock one shelf location (those of the jobs
    /// run there, newest first, each at the version last used there).
    ProgramsAtShelf {
        store: StoreId,
        aisle: u16,
        bay: u16,
        board: u8,
    },
    /// Store a goal confirmed in a teaching session as the next version
    /// of its program (the coordinator picks the version and keeps a
    /// revised program's actions).
    StoreTaught(crate::program::TaughtGoal),
    /// Admin: issue a link certificate for `member`, signing the
    /// request `csr_pem` (its key stays with the member); a robot
    /// enrolled before gets a new generation and loses the old one.
    Enroll {
        member: crate::access::Member,
        csr_pem: String,
    },
    /// Admin: revoke every credential of `member`, for good.
    Revoke(crate::access::Member),
    /// Admin: the link credentials issued, revoked ones included.
    ListCredentials,
    /// Admin: a new API token (shown once in the reply).
    IssueToken {
        name: crate::ids::AccessName,
        role: crate::access::Role,
    },
    RevokeToken(crate::ids::AccessName),
    ListTokens,
    /// Admin: the audit log, newest first.
    ListAudit {
        offset: u64,
        limit: u32,
    },
    /// Operator link: a consistent backup of the store, written by the
    /// coordinator to `dest` (an absolute path on its host, not yet
    /// existing) while it keeps serving.
    BackupStore {
        dest: String,
    },
    /// Robot, on its own key: is this attempt of the job still mine?
    /// `Done` if so, a `Conflict` error if the job was re-queued,
    /// given to another robot, cancelled or ended. An agent asks before
    /// the next item whenever its last answer is older than its fence
    /// period, so a robot cut off longer than its lease never places an
    /// item for a job that may have moved on.
    ConfirmAttempt {
        job: crate::ids::JobId,
        attempt: u32,
    },
    /// Shelf locations matching the query's filters, one page, in
    /// location order.
    ListShelves(crate::shelf::ShelfQuery),
    /// One shelf location.
    GetShelf(crate::shelf::ShelfId),
    /// Audit the known shelf locations the query matches (one page of
    /// them): one audit job each. Replies with the jobs queued.
    Scan(crate::shelf::ShelfQuery),
    /// The reach check a program version was confirmed with, if it was
    /// taught on a robot (`NotFound` otherwise).
    GetReach(crate::program::ProgramRef),
    /// A failed or cancelled job again: a new job with the same spec
    /// (the program version it ran), queued now. Replies `JobAccepted`.
    RetryJob(JobId),
    /// Sets a store's layout (replacing the one it had). Replies
    /// `LayoutStored`.
    PutLayout(crate::store_layout::StoreLayout),
    /// One store's layout (`NotFound` for a store without one).
    GetLayout(StoreId),
    /// Every store with a layout, summarised.
    ListLayouts,
    /// A shelf's fill over time (`NotFound` for a shelf never recorded).
    GetShelfHistory(crate::shelf::ShelfId),
    /// The fleet's sampled series, of one store or of every store: the
    /// newest `last` samples (all that are kept without it).
    GetFleetHistory {
        store: Option<StoreId>,
        last: Option<u32>,
    },
    /// Each store this coordinator serves, at a glance.
    ListSites,
    /// What this site knows of the chain (its library, conflicts, the
    /// other sites). Replies `Chain`.
    GetChain,
}

/// Longest backup path accepted.
pub const MAX_BACKUP_PATH: usize = 4096;

/// Most programs one import may carry.
pub const MAX_IMPORT: usize = 1000;

impl Validate for Request {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            Request::UploadProgram(program) => program.validate(),
            Request::GetProgram { id, version } => {
                id.validate()?;
                if *version == Some(0) {
                    return Err(ValidationError::OutOfRange { field: "version", value: 0.0, min: 1.0, max: f64::from(u32::MAX) });
                }
                Ok(())
            }
            Request::ListPrograms | Request::ListRobots | Request::ListLayouts | Request::ListSites | Request::GetChain => Ok(()),
            Request::RetryJob(id) => id.validate(),
            Request::PutLayout(layout) => layout.validate(),
            Request::GetLayout(store) => store.validate(),
            Request::GetShelfHistory(id) => id.store.validate(),
            Request::GetFleetHistory { store, .. } => store.validate(),
            Request::SubmitJob(spec) => spec.validate(),
            Request::GetJob(id) | Request::CancelJob(id) => id.validate(),
            Request::ListJobs(query) => query.validate(),
            Request::ListShelves(query) | Request::Scan(query) => query.validate(),
            Request::GetReach(program) => program.validate(),
            Request::GetShelf(id) => id.store.validate(),
            Request::PauseRobot(id) | Request::ResumeRobot(id) => id.validate(),
            Request::ListProgramVersions(id) => id.validate(),
            Request::ImportPrograms(programs) => {
                if programs.is_empty() {
                    return Err(ValidationError::Empty { field: "import.programs" });
                }
                crate::validate::bounded_len("import.programs", programs.len(), MAX_IMPORT)?;
                programs.validate()
            }
            Request::GetPrior => Ok(()),
            Request::ProgramsAtShelf { store, .. } => store.validate(),
            Request::StoreTaught(taught) => taught.validate(),
            Request::Enroll { member, csr_pem } => {
                member.validate()?;
                crate::validate::pem("enroll.csr", csr_pem, crate::access::MAX_PEM_LEN)
            }
            Request::Revoke(member) => member.validate(),
            Request::IssueToken { name, .. } | Request::RevokeToken(name) => name.validate(),
            Request::ListCredentials | Request::ListTokens => Ok(()),
            Request::ListAudit { limit, .. } => crate::validate::in_range("limit", (*limit).into(), 1.0, crate::access::MAX_AUDIT_PAGE.into()),
            Request::ConfirmAttempt { job, .. } => job.validate(),
            Request::BackupStore { dest } => {
                crate::validate::text("backup.dest", dest, MAX_BACKUP_PATH)?;
                if !dest.starts_with('/') {
                    return Err(ValidationError::Invalid { field: "backup.dest", reason: "must be an absolute path".into() });
                }
                Ok(())
            }
        }
    }
}
