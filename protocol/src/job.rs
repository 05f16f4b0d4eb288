//! Restocking jobs and their life cycle.

use serde::{Deserialize, Serialize};

use crate::arrangement::ShelfGeometry;
use crate::ids::{JobId, ProgramId, RobotId, StoreId};
use crate::program::ProgramRef;
use crate::robot::Progress;
use crate::validate::{bounded_len, in_range, text, Validate, ValidationError};
use crate::TimestampMs;

/// Longest failure or cancellation reason kept.
pub const MAX_REASON_LEN: usize = 400;
/// Highest priority; 0 is the lowest.
pub const MAX_PRIORITY: u8 = 9;
/// Most items one job may ask for (a full 12 × 7 × 5 arrangement).
pub const MAX_QUANTITY: u16 = 420;

/// Where in a store a shelf location is, and its free space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfLocation {
    pub aisle: u16,
    pub bay: u16,
    pub board: u8,
    pub geometry: ShelfGeometry,
}

impl std::fmt::Display for ShelfLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "aisle {} bay {} board {}", self.aisle, self.bay, self.board)
    }
}

impl Validate for ShelfLocation {
    fn validate(&self) -> Result<(), ValidationError> {
        self.geometry.validate()
    }
}

/// How many items to place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Quantity {
    Items(u16),
    /// Fill every empty slot of the goal arrangement.
    Fill,
    /// An audit: perceive the shelf and report its empty slots; place
    /// nothing (no arm motion).
    Audit,
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Quantity::Items(1) => write!(f, "1 item"),
            Quantity::Items(n) => write!(f, "{n} items"),
            Quantity::Fill => write!(f, "fill"),
            Quantity::Audit => write!(f, "audit"),
        }
    }
}

/// What a client asks for; the coordinator turns it into a [`RestockJob`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobSpec {
    pub store: StoreId,
    pub shelf: ShelfLocation,
    pub program: ProgramId,
    /// `None`: the newest version when the job is accepted.
    pub program_version: Option<u32>,
    pub quantity: Quantity,
    pub priority: u8,
    pub not_before_ms: Option<TimestampMs>,
    pub deadline_ms: Option<TimestampMs>,
}

/// A restocking job as stored and sent to a robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RestockJob {
    pub id: JobId,
    pub store: StoreId,
    pub shelf: ShelfLocation,
    pub program: ProgramRef,
    pub quantity: Quantity,
    pub priority: u8,
    pub created_ms: TimestampMs,
    pub not_before_ms: Option<TimestampMs>,
    pub deadline_ms: Option<TimestampMs>,
}

/// Where a job is in its life cycle.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum JobState {
    Queued,
    Assigned { robot: RobotId, attempt: u32 },
    Running { robot: RobotId, attempt: u32 },
    Completed { robot: RobotId, attempt: u32 },
    Failed { reason: String, attempt: u32 },
    Cancelled { reason: String },
}

/// For people: "assigned to fetch-3 (attempt 1)", "failed (attempt 2): …".
impl std::fmt::Display for JobState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JobState::Queued => write!(f, "queued"),
            JobState::Assigned { robot, attempt } => write!(f, "assigned to {robot} (attempt {attempt})"),
            JobState::Running { robot, attempt } => write!(f, "running on {robot} (attempt {attempt})"),
            JobState::Completed { robot, attempt } => write!(f, "completed by {robot} (attempt {attempt})"),
            JobState::Failed { reason, attempt } => write!(f, "failed (attempt {attempt}): {reason}"),
            JobState::Cancelled { reason } => write!(f, "cancelled: {reason}"),
        }
    }
}

impl JobState {
    /// Completed, failed and cancelled jobs never change again.
    pub fn is_terminal(&self) -> bool {
        matches!(self, JobState::Completed { .. } | JobState::Failed { .. } | JobState::Cancelled { .. })
    }

    /// Which state this is, without its details.
    pub fn kind(&self) -> JobStateKind {
        match self {
            JobState::Queued => JobStateKind::Queued,
            JobState::Assigned { .. } => JobStateKind::Assigned,
            JobState::Running { .. } => JobStateKind::Running,
            JobState::Completed { .. } => JobStateKind::Completed,
            JobState::Failed { .. } => JobStateKind::Failed,
            JobState::Cancelled { .. } => JobStateKind::Cancelled,
        }
    }

    /// The short name shown in tables and the API.
    pub fn name(&self) -> &'static str {
        self.kind().as_str()
    }

    /// The robot holding the job, if any.
    pub fn robot(&self) -> Option<&RobotId> {
        match self {
            JobState::Assigned { robot, .. } | JobState::Running { robot, .. } | JobState::Completed { robot, .. } => Some(robot),
            _ => None,
        }
    }
}

/// One timestamped state change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobTransition {
    pub at_ms: TimestampMs,
    pub state: JobState,
}

/// A job with its current state, progress and full history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobRecord {
    pub job: RestockJob,
    pub state: JobState,
    /// The attempt number of the newest assignment (0 before the first).
    pub attempt: u32,
    /// Items placed so far, over all attempts (a retry continues the count).
    pub progress: Progress,
    /// Items placed by earlier attempts: a retry of `Quantity::Items(n)` is
    /// assigned only the remainder.
    pub placed_before: u16,
    /// Why a queued job is not assigned yet (no robot in the store, all
    /// busy, waiting for its start time); `None` once assigned.
    pub waiting: Option<String>,
    pub history: Vec<JobTransition>,
    /// What made the coordinator create the job itself; `None` for a job a
    /// client submitted.
    #[serde(default)]
    pub cause: Option<JobCause>,
    /// What the fill left, by its robot's account: slots skipped with
    /// their reasons, and the slots its final look verified.
    #[serde(default)]
    pub outcome: JobOutcome,
}

/// Most skipped slots a job record keeps (a shelf's slots at the most).
pub const MAX_SKIPPED: usize = 512;

/// A goal slot a fill left unfilled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SkippedSlot {
    pub slot: crate::messages::robot_to_coordinator::SlotIndex,
    pub reason: String,
}

/// What a fill left, beside its progress.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobOutcome {
    /// Slots skipped (newest attempt's), at most [`MAX_SKIPPED`].
    pub skipped: Vec<SkippedSlot>,
    /// Slots placed that the final look saw on their slot; `None` before
    /// a final look.
    pub verified: Option<u16>,
}

/// Why the coordinator created a job on its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum JobCause {
    /// An audit found the shelf filled below its store's threshold.
    Audit {
        /// The audit job and the robot that ran it.
        audit: JobId,
        robot: RobotId,
        /// When the robot reported what it saw.
        seen_ms: TimestampMs,
        /// Goal slots seen filled, of all the goal's slots.
        filled: u16,
        slots: u16,
        /// The store's `restock_below`, in percent.
        threshold_pct: u8,
    },
}

impl std::fmt::Display for JobCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JobCause::Audit { audit, robot, filled, slots, threshold_pct, .. } => {
                write!(f, "queued by audit {audit} of {robot}: {filled} of {slots} slots filled, below {threshold_pct}%")
            }
        }
    }
}

impl JobRecord {
    /// A fresh record for a newly accepted job.
    pub fn queued(job: RestockJob, at_ms: TimestampMs) -> Self {
        JobRecord {
            job,
            state: JobState::Queued,
            attempt: 0,
            progress: Progress::default(),
            placed_before: 0,
            waiting: None,
            history: vec![JobTransition { at_ms, state: JobState::Queued }],
            cause: None,
            outcome: JobOutcome::default(),
        }
    }

    /// Moves to `state`, keeping the history.
    pub fn transition(&mut self, state: JobState, at_ms: TimestampMs) {
        self.history.push(JobTransition { at_ms, state: state.clone() });
        self.state = state;
    }
}

impl Validate for Quantity {
    fn validate(&self) -> Result<(), ValidationError> {
        if let Quantity::Items(n) = *self {
            in_range("job.quantity", n.into(), 1.0, MAX_QUANTITY.into())?;
        }
        Ok(())
    }
}

fn check_times(not_before: Option<TimestampMs>, deadline: Option<TimestampMs>) -> Result<(), ValidationError> {
    if let (Some(start), Some(end)) = (not_before, deadline) {
        if end < start {
            return Err(ValidationError::Invalid { field: "job.deadline_ms", reason: "deadline before earliest start".into() });
        }
    }
    Ok(())
}

impl Validate for JobSpec {
    fn validate(&self) -> Result<(), ValidationError> {
        self.store.validate()?;
        self.shelf.validate()?;
        self.program.validate()?;
        if self.program_version == Some(0) {
            return Err(ValidationError::OutOfRange { field: "job.program_version", value: 0.0, min: 1.0, max: f64::from(u32::MAX) });
        }
        self.quantity.validate()?;
        in_range("job.priority", self.priority.into(), 0.0, MAX_PRIORITY.into())?;
        check_times(self.not_before_ms, self.deadline_ms)
    }
}

impl Validate for RestockJob {
    fn validate(&self) -> Result<(), ValidationError> {
        self.id.validate()?;
        self.store.validate()?;
        self.shelf.validate()?;
        self.program.validate()?;
        self.quantity.validate()?;
        in_range("job.priority", self.priority.into(), 0.0, MAX_PRIORITY.into())?;
        check_times(self.not_before_ms, self.deadline_ms)
    }
}

impl Validate for JobState {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            JobState::Queued => Ok(()),
            JobState::Assigned { robot, .. } | JobState::Running { robot, .. } | JobState::Completed { robot, .. } => robot.validate(),
            JobState::Failed { reason, .. } | JobState::Cancelled { reason } => text("job.reason", reason, MAX_REASON_LEN),
        }
    }
}

impl Validate for JobRecord {
    fn validate(&self) -> Result<(), ValidationError> {
        self.job.validate()?;
        self.state.validate()?;
        self.progress.validate()?;
        if let Some(w) = &self.waiting {
            text("job.waiting", w, MAX_REASON_LEN)?;
        }
        if self.placed_before > self.progress.placed {
            return Err(ValidationError::Invalid { field: "job.placed_before", reason: "more than placed in all".into() });
        }
        bounded_len("job.history", self.history.len(), 10_000)?;
        if let Some(JobCause::Audit { audit, robot, filled, slots, threshold_pct, .. }) = &self.cause {
            audit.validate()?;
            robot.validate()?;
            if filled > slots || *threshold_pct > 100 {
                return Err(ValidationError::Invalid { field: "job.cause", reason: "more slots filled than the goal has, or a threshold over 100%".into() });
            }
        }
        bounded_len("job.outcome.skipped", self.outcome.skipped.len(), MAX_SKIPPED)?;
        self.outcome.skipped.iter().try_for_each(|s| text("job.outcome.reason", &s.reason, MAX_REASON_LEN))?;
        self.history.iter().try_for_each(|t| t.state.validate())
    }
}

/// A job state without its details, as filters name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum JobStateKind {
    Queued,
    Assigned,
    Running,
    Completed,
    Failed,
    Cancelled,
}

impl JobStateKind {
    pub const ALL: [JobStateKind; 6] = [Self::Queued, Self::Assigned, Self::Running, Self::Completed, Self::Failed, Self::Cancelled];

    /// Completed, failed and cancelled.
    pub fn is_terminal(self) -> bool {
        matches!(self, JobStateKind::Completed | JobStateKind::Failed | JobStateKind::Cancelled)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Assigned => "assigned",
            Self::Running => "running",
            Self::Completed => "completed",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
        }
    }

    /// The state named `name`, or an error listing the names.
    pub fn parse(name: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|k| k.as_str() == name).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|k| k.as_str()).collect();
            format!("unknown state {name:?}; one of {}", names.join(", "))
        })
    }
}

/// Most records one job listing returns.
pub const MAX_JOB_PAGE: u32 = 500;

/// Which jobs a listing returns: filters, then one page of the matches.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobQuery {
    pub state: Option<JobStateKind>,
    pub store: Option<StoreId>,
    /// Jobs restocking this aisle, bay or board.
    pub aisle: Option<u16>,
    pub bay: Option<u16>,
    pub board: Option<u8>,
    pub offset: u32,
    /// 1 to [`MAX_JOB_PAGE`].
    pub limit: u32,
}

impl JobQuery {
    /// Every job, one page at `offset`.
    pub fn page(offset: u32, limit: u32) -> Self {
        JobQuery { offset, limit, ..JobQuery::default() }
    }

    pub fn matches(&self, record: &JobRecord) -> bool {
        let shelf = &record.job.shelf;
        self.state.is_none_or(|k| record.state.kind() == k)
            && self.store.as_ref().is_none_or(|s| &record.job.store == s)
            && self.aisle.is_none_or(|a| shelf.aisle == a)
            && self.bay.is_none_or(|b| shelf.bay == b)
            && self.board.is_none_or(|b| shelf.board == b)
    }
}

impl Validate for JobQuery {
    fn validate(&self) -> Result<(), ValidationError> {
        if let Some(store) = &self.store {
            store.validate()?;
        }
        in_range("limit", self.limit.into(), 1.0, MAX_JOB_PAGE.into())
    }
}

/// One page of a job listing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobPage {
    /// Jobs matching the query's filters.
    pub total: u32,
    pub offset: u32,
    pub jobs: Vec<JobRecord>,
}

impl Validate for JobPage {
    fn validate(&self) -> Result<(), ValidationError> {
        bounded_len("jobs", self.jobs.len(), MAX_JOB_PAGE as usize)?;
        self.jobs.validate()
    }
}
