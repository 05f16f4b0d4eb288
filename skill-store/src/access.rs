//! The access records the coordinator keeps beside its fleet data: link
//! credentials (enrolments and revocations), API tokens (their SHA-256, never
//! the token) and the audit log, bounded to its newest entries.

use protocol::{AccessName, AuditEntry, AuditPage, CredentialRecord, TokenInfo};

use crate::Result;

/// Most audit entries kept; the oldest go first.
pub const MAX_AUDIT_ENTRIES: u64 = 100_000;

/// A token as stored: what it may do and the hex SHA-256 of the secret.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StoredToken {
    pub info: TokenInfo,
    pub sha256: String,
}

impl protocol::Validate for StoredToken {
    fn validate(&self) -> std::result::Result<(), protocol::ValidationError> {
        self.info.validate()?;
        if self.sha256.len() != 64 || !self.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(protocol::ValidationError::Invalid { field: "token.sha256", reason: "not a hex SHA-256".into() });
        }
        Ok(())
    }
}

/// Persistence of access records; every write is durable on return.
pub trait AccessStorage: Send + Sync + 'static {
    /// Inserts or replaces a credential (by member and generation).
    fn put_credential(&self, record: &CredentialRecord) -> Result<()>;
    /// Every credential issued, oldest first.
    fn credentials(&self) -> Result<Vec<CredentialRecord>>;

    /// Inserts or replaces a token by name.
    fn put_token(&self, token: &StoredToken) -> Result<()>;
    /// Removes a token; whether it existed.
    fn delete_token(&self, name: &AccessName) -> Result<bool>;
    fn tokens(&self) -> Result<Vec<StoredToken>>;

    /// Appends an entry (its `seq` is assigned here) and drops the oldest
    /// beyond [`MAX_AUDIT_ENTRIES`]; returns the entry's seq.
    fn append_audit(&self, entry: AuditEntry) -> Result<u64>;
    /// Entries newest first, from `offset`.
    fn audit(&self, offset: u64, limit: u32) -> Result<AuditPage>;
}

/// The storage key of a credential: member, then generation (big endian,
/// so one member's generations sort in order).
pub(crate) fn credential_key(record: &CredentialRecord) -> Vec<u8> {
    let member = match &record.member {
        protocol::Member::Robot { robot, store } => format!("robot\0{store}\0{robot}"),
        protocol::Member::Operator(name) => format!("operator\0{name}"),
        protocol::Member::Site(site) => format!("site\0{site}"),
    };
    let mut key = member.into_bytes();
    key.push(0);
    key.extend_from_slice(&record.generation.to_be_bytes());
    key
}
