//! Messages, grouped by the direction they travel. Each direction has one
//! enum, the unit of [`crate::wire::encode`], so a receiver never guesses the
//! type of a payload.

use serde::{Deserialize, Serialize};

/// Published by a robot agent.
pub mod robot_to_coordinator {
    use super::*;
    use crate::ids::{JobId, RobotId};
    use crate::job::MAX_REASON_LEN;
    use crate::robot::RobotState;
    use crate::validate::{in_range, text, Validate, ValidationError};

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum RobotMessage {
        /// Periodic state, on the robot's `state` key.
        State(RobotState),
        /// A job event, on the robot's `event` key.
        Job(JobReport),
    }

    /// Grid index of a goal slot.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub struct SlotIndex {
        pub row: u8,
        pub column: u8,
        pub stack: u8,
    }

    /// What happened to a job. `placed`/`total` count items of this job.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum JobEvent {
        Started {
            total: u16,
        },
        Placed {
            slot: SlotIndex,
            placed: u16,
            total: u16,
        },
        Completed {
            placed: u16,
        },
        Failed {
            reason: String,
            placed: u16,
        },
        /// The robot stopped the job because the coordinator cancelled it.
        Cancelled {
            placed: u16,
        },
        /// An audit's finding: the goal slots the robot saw empty.
        Audited {
            empty: Vec<SlotIndex>,
        },
    }

    /// A job event from one attempt. `seq` is the robot's event counter for
    /// the attempt, so duplicates and reordering are detectable.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub struct JobReport {
        pub robot: RobotId,
        pub job: JobId,
        pub attempt: u32,
        pub seq: u32,
        pub event: JobEvent,
    }

    /// Why a teaching step was refused, so the dashboard can tell a bad
    /// step (400) from a lost session (404) and a busy robot (409).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum TeachErrorKind {
        /// The step is invalid or would rule out every arrangement.
        Refused,
        /// No such session on this robot (expired, closed or never started).
        NoSession,
        /// The robot holds as many sessions as it will.
        Busy,
    }

    /// A robot's answer to a [`super::coordinator_to_robot::TeachRequest`],
    /// the reply of its `teach` queryable.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum TeachReply {
        View(crate::teach::TeachView),
        /// The session's goal is confirmed: the view, and the actions this
        /// robot performs it with (its standard demonstrated actions for
        /// the product and goal).
        Confirmed {
            view: crate::teach::TeachView,
            actions: Vec<crate::program::Action>,
        },
        Closed,
        Error {
            kind: TeachErrorKind,
            message: String,
        },
    }

    impl Validate for TeachReply {
        fn validate(&self) -> Result<(), ValidationError> {
            match self {
                TeachReply::View(view) => view.validate(),
                TeachReply::Confirmed { view, actions } => {
                    view.validate()?;
                    if view.confirmed.is_none() {
                        return Err(ValidationError::Invalid { field: "teach.view", reason: "a confirmation without a goal".into() });
                    }
                    crate::validate::bounded_len("teach.actions", actions.len(), crate::program::MAX_ACTIONS)?;
                    actions.validate()
                }
                TeachReply::Closed => Ok(()),
                TeachReply::Error { message, .. } => text("teach.message", message, MAX_REASON_LEN),
            }
        }
    }

    impl Validate for RobotMessage {
        fn validate(&self) -> Result<(), ValidationError> {
            match self {
                RobotMessage::State(state) => state.validate(),
                RobotMessage::Job(report) => report.validate(),
            }
        }
    }

    impl Validate for JobReport {
        fn validate(&self) -> Result<(), ValidationError> {
            self.robot.validate()?;
            self.job.validate()?;
            if self.attempt == 0 {
                return Err(ValidationError::OutOfRange { field: "report.attempt", value: 0.0, min: 1.0, max: f64::from(u32::MAX) });
            }
            let max = f64::from(crate::job::MAX_QUANTITY);
            match &self.event {
                JobEvent::Started { total } => in_range("report.total", (*total).into(), 0.0, max),
                JobEvent::Placed { placed, total, .. } => {
                    in_range("report.total", (*total).into(), 1.0, max)?;
                    in_range("report.placed", (*placed).into(), 1.0, (*total).into())
                }
                JobEvent::Completed { placed } | JobEvent::Cancelled { placed } => in_range("report.placed", (*placed).into(), 0.0, max),
                JobEvent::Failed { reason, placed } => {
                    text("report.reason", reason, MAX_REASON_LEN)?;
                    in_range("report.placed", (*placed).into(), 0.0, max)
                }
                JobEvent::Audited { empty } => crate::validate::bounded_len("report.empty", empty.len(), crate::job::MAX_QUANTITY.into()),
            }
        }
    }
}

/// Sent by the coordinator to one robot, on the robot's `command` key.
pub mod coordinator_to_robot {
    use super::*;
    use crate::ids::JobId;
    use crate::job::RestockJob;
    use crate::validate::{Validate, ValidationError};

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum Command {
        /// Run `job`; reports carry `attempt`. `assigned_at_us` is when the
        /// coordinator decided (µs since the epoch), for latency monitoring.
        Assign {
            job: RestockJob,
            attempt: u32,
            assigned_at_us: u64,
        },
        /// Stop `job` cleanly after the current item.
        Cancel {
            job: JobId,
            attempt: u32,
        },
        /// Finish the current item, then take no new work.
        Pause,
        Resume,
        /// Drive to the dock and charge until full; no work meanwhile.
        Charge,
    }

    /// A teaching session's step, sent as a query to the robot's `teach`
    /// key: the robot hosts the session (it perceives the demonstrations).
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum TeachRequest {
        /// Opens session `session` for `product` on a shelf of `shelf`.
        Start {
            session: u64,
            product: crate::Product,
            shelf: crate::ShelfGeometry,
        },
        Step {
            session: u64,
            step: crate::teach::TeachStep,
        },
        /// The current view, unchanged.
        View {
            session: u64,
        },
        Close {
            session: u64,
        },
    }

    impl Validate for TeachRequest {
        fn validate(&self) -> Result<(), ValidationError> {
            match self {
                TeachRequest::Start { product, shelf, .. } => {
                    product.validate()?;
                    shelf.validate()
                }
                TeachRequest::Step { step, .. } => step.validate(),
                TeachRequest::View { .. } | TeachRequest::Close { .. } => Ok(()),
            }
        }
    }

    impl Validate for Command {
        fn validate(&self) -> Result<(), ValidationError> {
            match self {
                Command::Assign { job, .. } => job.validate(),
                Command::Cancel { job, .. } => job.validate(),
                Command::Pause | Command::Resume | Command::Charge => Ok(()),
            }
        }
    }
}

/// Requests to the coordinator's API queryable, from agents (programs) and
/// from operator tools (jobs, robots).
pub mod client_to_coordinator {
    use super::*;
    use crate::ids::{JobId, ProgramId, RobotId, StoreId};
    use crate::job::{JobQuery, JobSpec};
    use crate::program::ShelfProgram;
    use crate::validate::{Validate, ValidationError};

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
                Request::ListPrograms | Request::ListRobots => Ok(()),
                Request::SubmitJob(spec) => spec.validate(),
                Request::GetJob(id) | Request::CancelJob(id) => id.validate(),
                Request::ListJobs(query) => query.validate(),
                Request::ListShelves(query) | Request::Scan(query) => query.validate(),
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
}

/// Replies of the coordinator's API queryable.
pub mod coordinator_to_client {
    use super::*;
    use crate::ids::{JobId, ProgramId};
    use crate::job::{JobPage, JobRecord};
    use crate::program::{ProgramRef, ShelfProgram};
    use crate::robot::RobotState;
    use crate::validate::{Validate, ValidationError};

    /// Why a request failed, so clients can react without parsing text.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum ErrorKind {
        /// The request was malformed or invalid.
        BadRequest,
        NotFound,
        /// The request conflicts with stored state (e.g. a version exists).
        Conflict,
        /// The coordinator could not complete it (storage failure).
        Internal,
    }

    /// The newest version of a program, for listings.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub struct ProgramSummary {
        pub id: ProgramId,
        pub latest_version: u32,
        pub product: String,
        pub goal: crate::Arrangement,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub enum Reply {
        ProgramStored(ProgramRef),
        Program(ShelfProgram),
        Programs(Vec<ProgramSummary>),
        JobAccepted(JobId),
        Job(JobRecord),
        Jobs(JobPage),
        Robots(Vec<RobotState>),
        Done,
        Error {
            kind: ErrorKind,
            message: String,
        },
        ProgramVersions(Vec<ShelfProgram>),
        Imported(ImportCounts),
        Prior(FleetPrior),
        Enrolled(crate::access::Enrolment),
        Credentials(Vec<crate::access::CredentialRecord>),
        TokenIssued(crate::access::IssuedToken),
        Tokens(Vec<crate::access::TokenInfo>),
        Audit(crate::access::AuditPage),
        BackedUp(StoreBackup),
        Shelves(crate::shelf::ShelfPage),
        Shelf(crate::shelf::ShelfRecord),
        /// Jobs queued by one request (a scan's audits).
        Queued(Vec<JobId>),
    }

    /// A backup the coordinator wrote: it holds every write acknowledged
    /// up to `generation`.
    #[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub struct StoreBackup {
        pub path: String,
        pub generation: u64,
        pub records: u64,
        pub bytes: u64,
    }

    /// Import result: versions newly stored and versions already present.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub struct ImportCounts {
        pub stored: u32,
        pub unchanged: u32,
    }

    /// The value a reply carries, for callers that know which reply their
    /// request calls for: `Err` gives back any other reply.
    // The unexpected reply is handed back whole, only on the error path.
    #[allow(clippy::result_large_err)]
    pub trait FromReply: Sized {
        fn from_reply(reply: Reply) -> Result<Self, Reply>;
    }

    macro_rules! from_reply {
        ($($ty:ty => $variant:ident),* $(,)?) => {$(
            impl FromReply for $ty {
                fn from_reply(reply: Reply) -> Result<Self, Reply> {
                    match reply {
                        Reply::$variant(value) => Ok(value),
                        other => Err(other),
                    }
                }
            }
        )*};
    }

    from_reply! {
        ProgramRef => ProgramStored,
        ShelfProgram => Program,
        Vec<ProgramSummary> => Programs,
        JobId => JobAccepted,
        JobRecord => Job,
        JobPage => Jobs,
        Vec<RobotState> => Robots,
        Vec<ShelfProgram> => ProgramVersions,
        ImportCounts => Imported,
        FleetPrior => Prior,
        crate::access::Enrolment => Enrolled,
        Vec<crate::access::CredentialRecord> => Credentials,
        crate::access::IssuedToken => TokenIssued,
        Vec<crate::access::TokenInfo> => Tokens,
        crate::access::AuditPage => Audit,
        StoreBackup => BackedUp,
        crate::shelf::ShelfPage => Shelves,
        crate::shelf::ShelfRecord => Shelf,
        Vec<JobId> => Queued,
    }

    /// `Done`: the request was carried out and returns nothing.
    impl FromReply for () {
        fn from_reply(reply: Reply) -> Result<Self, Reply> {
            match reply {
                Reply::Done => Ok(()),
                other => Err(other),
            }
        }
    }

    /// The fleet's prior over arrangements, as weights in the enumeration
    /// order of the agents' hypothesis space (`space` names it). Published
    /// on [`crate::keys::FLEET_PRIOR`] whenever it changes.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
    pub struct FleetPrior {
        /// Grows with every change.
        pub revision: u64,
        /// The hypothesis space the weights are ordered by.
        pub space: String,
        /// Normalized probabilities, one per hypothesis.
        pub probabilities: Vec<f64>,
        /// Confirmed programs the prior has learned from.
        pub programs_learned: u32,
    }

    impl Validate for FleetPrior {
        fn validate(&self) -> Result<(), ValidationError> {
            crate::validate::text("prior.space", &self.space, 64)?;
            crate::validate::bounded_len("prior.probabilities", self.probabilities.len(), 4096)?;
            if self.probabilities.is_empty() {
                return Err(ValidationError::Empty { field: "prior.probabilities" });
            }
            for p in &self.probabilities {
                crate::validate::in_range("prior.probabilities", *p, 0.0, 1.0)?;
            }
            let total: f64 = self.probabilities.iter().sum();
            if (total - 1.0).abs() > 1e-6 {
                return Err(ValidationError::Invalid { field: "prior.probabilities", reason: format!("sum {total}, expected 1") });
            }
            Ok(())
        }
    }

    impl Validate for Reply {
        fn validate(&self) -> Result<(), ValidationError> {
            match self {
                Reply::ProgramStored(r) => r.validate(),
                Reply::Program(p) => p.validate(),
                Reply::Programs(list) => list.iter().try_for_each(|s| s.id.validate().and_then(|_| s.goal.validate())),
                Reply::JobAccepted(id) => id.validate(),
                Reply::Job(record) => record.validate(),
                Reply::Jobs(page) => page.validate(),
                Reply::Robots(robots) => robots.validate(),
                Reply::Done | Reply::Error { .. } | Reply::Imported(_) => Ok(()),
                Reply::ProgramVersions(list) => list.validate(),
                Reply::Prior(prior) => prior.validate(),
                Reply::Enrolled(e) => e.validate(),
                Reply::Credentials(list) => list.validate(),
                Reply::TokenIssued(t) => t.info.validate(),
                Reply::Tokens(list) => list.validate(),
                Reply::Audit(page) => page.validate(),
                Reply::BackedUp(b) => crate::validate::text("backup.path", &b.path, super::client_to_coordinator::MAX_BACKUP_PATH),
                Reply::Shelves(page) => page.validate(),
                Reply::Shelf(shelf) => shelf.validate(),
                Reply::Queued(jobs) => {
                    crate::validate::bounded_len("queued", jobs.len(), crate::shelf::MAX_SHELF_PAGE as usize)?;
                    jobs.validate()
                }
            }
        }
    }
}
