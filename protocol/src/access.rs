//! Who may do what: API roles and tokens, link credentials (enrolment and
//! revocation), and the audit log of every change an operator made. The
//! coordinator keeps them; operator tools ask for them over the API.

use serde::{Deserialize, Serialize};

use crate::ids::{AccessName, RobotId, StoreId};
use crate::validate::{bounded_len, pem, text, Validate, ValidationError};
use crate::TimestampMs;

/// What an API token may do, each role including the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Read: robots, jobs, programs, shelves, the prior, the event stream.
    Viewer,
    /// Viewer, and submit, cancel, pause, resume, teach.
    Operator,
    /// Operator, and import programs, tokens, enrolment, revocation, audit.
    Admin,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Viewer, Role::Operator, Role::Admin];

    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Admin => "admin",
        }
    }

    pub fn parse(name: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|r| r.as_str() == name).ok_or_else(|| format!("unknown role {name:?}; one of viewer, operator, admin"))
    }

    /// Whether this role may do what `needed` may.
    pub fn allows(self, needed: Role) -> bool {
        self >= needed
    }
}

/// An API token as listed (the token itself is shown once, at issue).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct TokenInfo {
    pub name: AccessName,
    pub role: Role,
    pub issued_ms: TimestampMs,
}

/// A freshly issued token: `token` is the bearer secret, never stored.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct IssuedToken {
    pub info: TokenInfo,
    pub token: String,
}

/// Who a link credential belongs to.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Member {
    Robot {
        robot: RobotId,
        store: StoreId,
    },
    Operator(AccessName),
    /// A site of the chain (a store's coordinator), on headquarters' chain
    /// router: it may speak only for itself there, and nothing on the
    /// fleet link.
    Site(StoreId),
}

/// A credential the coordinator issued for the fleet link.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CredentialRecord {
    pub member: Member,
    /// Counts the credentials issued to this member: a re-enrolled robot
    /// gets a new common name, so a revoked one never works again.
    pub generation: u32,
    /// The certificate's common name, which the link's access control
    /// matches.
    pub common_name: String,
    pub issued_ms: TimestampMs,
    pub revoked_ms: Option<TimestampMs>,
}

/// A certificate issued at enrolment, with the fleet CA to trust.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Enrolment {
    pub record: CredentialRecord,
    pub certificate_pem: String,
    pub ca_pem: String,
    /// Where the coordinator's fleet link listens.
    pub endpoints: Vec<String>,
}

/// One change an operator made, kept for admins.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuditEntry {
    /// Grows with every entry.
    pub seq: u64,
    pub at_ms: TimestampMs,
    /// The token name or operator credential that made it.
    pub who: String,
    /// What was done, e.g. "POST /api/jobs" or "robot enroll".
    pub action: String,
    /// The outcome, e.g. "201" or "refused: ...".
    pub outcome: String,
}

/// A page of the audit log, newest first.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuditPage {
    pub total: u64,
    pub entries: Vec<AuditEntry>,
}

/// Most text a PEM field of a request may carry.
pub const MAX_PEM_LEN: usize = 16 * 1024;
/// Most entries one audit page carries.
pub const MAX_AUDIT_PAGE: u32 = 500;

impl Validate for Member {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            Member::Robot { robot, store } => robot.validate().and_then(|_| store.validate()),
            Member::Operator(name) => name.validate(),
            Member::Site(site) => site.validate(),
        }
    }
}

impl Validate for TokenInfo {
    fn validate(&self) -> Result<(), ValidationError> {
        self.name.validate()
    }
}

impl Validate for CredentialRecord {
    fn validate(&self) -> Result<(), ValidationError> {
        self.member.validate()?;
        text("credential.common_name", &self.common_name, 200)
    }
}

impl Validate for Enrolment {
    fn validate(&self) -> Result<(), ValidationError> {
        self.record.validate()?;
        pem("enrolment.certificate", &self.certificate_pem, MAX_PEM_LEN)?;
        pem("enrolment.ca", &self.ca_pem, MAX_PEM_LEN)?;
        bounded_len("enrolment.endpoints", self.endpoints.len(), 16)?;
        self.endpoints.iter().try_for_each(|e| text("enrolment.endpoint", e, 200))
    }
}

impl Validate for AuditEntry {
    fn validate(&self) -> Result<(), ValidationError> {
        text("audit.who", &self.who, 200)?;
        text("audit.action", &self.action, 400)?;
        text("audit.outcome", &self.outcome, 400)
    }
}

impl Validate for AuditPage {
    fn validate(&self) -> Result<(), ValidationError> {
        bounded_len("audit.entries", self.entries.len(), MAX_AUDIT_PAGE as usize)?;
        self.entries.validate()
    }
}
