//! Replies of the coordinator's API queryable.

use crate::ids::{JobId, ProgramId};
use crate::job::{JobPage, JobRecord};
use crate::program::{ProgramRef, ShelfProgram};
use crate::robot::RobotState;
use crate::validate::{Validate, ValidationError};
use serde::{Deserialize, Serialize};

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

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ErrorKind::BadRequest => "a bad request",
            ErrorKind::NotFound => "not found",
            ErrorKind::Conflict => "a conflict",
            ErrorKind::Internal => "an internal failure",
        })
    }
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
    Reach(crate::reach::ReachReport),
    /// A store's layout was stored.
    LayoutStored(crate::store_layout::LayoutSummary),
    Layout(crate::store_layout::StoreLayout),
    Layouts(Vec<crate::store_layout::LayoutSummary>),
    ShelfHistory(crate::history::ShelfHistory),
    FleetHistory(crate::history::FleetHistory),
    Sites(Vec<crate::site::SiteSummary>),
    Chain(crate::site::ChainStatus),
}

/// Most stores one listing of layouts returns.
pub const MAX_LAYOUTS: usize = 10_000;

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
    crate::reach::ReachReport => Reach,
    crate::store_layout::LayoutSummary => LayoutStored,
    crate::store_layout::StoreLayout => Layout,
    Vec<crate::store_layout::LayoutSummary> => Layouts,
    Vec<crate::site::SiteSummary> => Sites,
    crate::site::ChainStatus => Chain,
    crate::history::ShelfHistory => ShelfHistory,
    crate::history::FleetHistory => FleetHistory,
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
            Reply::Reach(report) => report.validate(),
            Reply::LayoutStored(summary) => summary.store.validate(),
            Reply::Layout(layout) => layout.validate(),
            Reply::Layouts(list) => {
                crate::validate::bounded_len("layouts", list.len(), MAX_LAYOUTS)?;
                list.iter().try_for_each(|l| l.store.validate())
            }
            Reply::ShelfHistory(history) => history.validate(),
            Reply::FleetHistory(history) => history.validate(),
            Reply::Sites(sites) => {
                crate::validate::bounded_len("sites", sites.len(), crate::site::MAX_SITES)?;
                sites.iter().try_for_each(|s| s.validate())
            }
            Reply::Chain(status) => status.validate(),
        }
    }
}
