//! Who belongs to the fleet and what each may do.
//!
//! - The fleet link is mutual TLS with the fleet's own CA ([`pki`]), and
//!   Zenoh's access control ([`acl`]) admits each member to its own keys by
//!   its certificate's common name. Enrolment signs a member's request under
//!   a new common name (`robot.<store>.<robot>.g<generation>`); revocation
//!   drops every generation of the member from the access control, for
//!   good, and puts its certificates on the CA's revocation list, which the
//!   router's TLS listener checks: a revoked certificate fails the
//!   handshake. Zenoh reads both only when a session opens, so either
//!   change makes the server reopen its router session (members reconnect
//!   within about a second; see `server`).
//! - What Zenoh refuses on the link (TLS handshakes, access-control
//!   denials) is counted for `/metrics` ([`link_refusals`]).
//! - HTTP callers carry bearer tokens with a role ([`tokens`]).
//! - Every change an operator makes is kept in the audit log.
//!
//! [`Security::handle`] answers the API's access requests (enrol, revoke,
//! tokens, audit), which only operator credentials can reach.

pub mod acl;
pub mod link_refusals;
pub mod pki;
pub mod tokens;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use fleet_link::credentials::{BundleInfo, Credentials, Identity, BUNDLE_FORMAT};
use fleet_link::RouterSecurity;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::{AccessName, AuditEntry, CredentialRecord, Enrolment, Member, TimestampMs, MAX_AUDIT_PAGE};
use skill_store::Storage;

use crate::error::CoordinatorError;
pub use acl::ExtraRule;
use pki::Pki;
use tokens::TokenBook;

/// The operator credential `serve` writes for its own host's tools.
pub const ADMIN_NAME: &str = "admin";

/// The common name of `member`'s credential of `generation`.
pub fn common_name(member: &Member, generation: u32) -> String {
    match member {
        Member::Robot { robot, store } => format!("robot.{store}.{robot}.g{generation}"),
        Member::Operator(name) => format!("operator.{name}.g{generation}"),
        Member::Site(site) => format!("site.{site}.g{generation}"),
    }
}

/// The files and rules a secured router session opens with.
pub struct RouterParts {
    ca: PathBuf,
    certificate: PathBuf,
    private_key: PathBuf,
    revocation_list: PathBuf,
    access_control: serde_json::Value,
}

impl RouterParts {
    /// [`fleet_link::RouterSecurity`] borrowing from these parts.
    pub fn borrow(&self) -> RouterSecurity<'_> {
        RouterSecurity {
            ca: &self.ca,
            certificate: &self.certificate,
            private_key: &self.private_key,
            revocation_list: &self.revocation_list,
            access_control: self.access_control.clone(),
        }
    }
}

/// The secured link: the CA and the router's credentials.
struct LinkPki {
    pki: Pki,
    router_cert: PathBuf,
    router_key: PathBuf,
    endpoints: Vec<String>,
    /// Where sites dial headquarters' chain router (its site credentials
    /// name these).
    chain_endpoints: Vec<String>,
}

pub struct Security {
    pub tokens: Arc<TokenBook>,
    storage: Arc<dyn Storage>,
    link: Option<LinkPki>,
    extra_rules: Vec<ExtraRule>,
}

impl Security {
    /// Plain link (no TLS, no access control), tokens still enforced on
    /// HTTP.
    pub fn plain(storage: Arc<dyn Storage>) -> Result<Self, CoordinatorError> {
        Ok(Security { tokens: Arc::new(TokenBook::load(storage.clone())?), storage, link: None, extra_rules: Vec::new() })
    }

    /// Mutual TLS: the CA in `pki_dir` (created on first use), the router's
    /// certificate for `names`, members told to dial `endpoints`.
    pub fn mutual_tls(storage: Arc<dyn Storage>, pki_dir: &Path, names: &[String], endpoints: Vec<String>) -> Result<Self, CoordinatorError> {
        let pki = Pki::load_or_create(pki_dir)?;
        let (router_cert, router_key) = pki.router_credentials(names)?;
        let link = LinkPki { pki, router_cert, router_key, endpoints, chain_endpoints: Vec::new() };
        Ok(Security { tokens: Arc::new(TokenBook::load(storage.clone())?), storage, link: Some(link), extra_rules: Vec::new() })
    }

    /// Rules every operator credential also gets (the benchmark's keys).
    pub fn with_extra_rules(mut self, rules: Vec<ExtraRule>) -> Self {
        self.extra_rules = rules;
        self
    }

    /// Names the endpoints of this coordinator's chain router, for the
    /// sites' credentials.
    pub fn with_chain_endpoints(mut self, endpoints: Vec<String>) -> Self {
        if let Some(link) = &mut self.link {
            link.chain_endpoints = endpoints;
        }
        self
    }

    pub fn is_secured(&self) -> bool {
        self.link.is_some()
    }

    /// The robots holding a valid credential, with the store it names.
    pub fn enrolled_robots(&self) -> Result<Vec<(protocol::RobotId, protocol::StoreId)>, CoordinatorError> {
        Ok(self
            .storage
            .credentials()?
            .into_iter()
            .filter(|c| c.revoked_ms.is_none())
            .filter_map(|c| match c.member {
                Member::Robot { robot, store } => Some((robot, store)),
                Member::Operator(_) | Member::Site(_) => None,
            })
            .collect())
    }

    /// What the router session opens with: TLS files, the revocation list
    /// of every credential revoked so far (written now), and the access
    /// control of the credentials valid now.
    pub fn router_security(&self, now: TimestampMs) -> Result<Option<RouterParts>, CoordinatorError> {
        let Some(link) = &self.link else { return Ok(None) };
        let (revoked, active): (Vec<CredentialRecord>, Vec<CredentialRecord>) = self.storage.credentials()?.into_iter().partition(|c| c.revoked_ms.is_some());
        let listed: Vec<(&str, TimestampMs)> = revoked.iter().map(|c| (c.common_name.as_str(), c.revoked_ms.unwrap_or(now))).collect();
        let revocation_list = link.pki.write_revocation_list(&listed, now)?;
        Ok(Some(RouterParts {
            ca: link.pki.ca_path(),
            certificate: link.router_cert.clone(),
            private_key: link.router_key.clone(),
            revocation_list,
            access_control: acl::access_control(&active, &self.extra_rules),
        }))
    }

    /// What the chain router opens with when it listens on `tls/`: the
    /// same CA and router certificate as the fleet link, and the chain's
    /// access control for the sites valid now (`None` on a plain link).
    pub fn chain_router_security(&self, now: TimestampMs) -> Result<Option<RouterParts>, CoordinatorError> {
        let Some(mut parts) = self.router_security(now)? else { return Ok(None) };
        let active: Vec<CredentialRecord> = self.storage.credentials()?.into_iter().filter(|c| c.revoked_ms.is_none()).collect();
        parts.access_control = acl::chain_access_control(&active);
        Ok(Some(parts))
    }

    fn link(&self) -> Result<&LinkPki, CoordinatorError> {
        self.link.as_ref().ok_or_else(|| CoordinatorError::Config("the fleet link runs without TLS (link_security: none); nothing to enrol".into()))
    }

    /// Signs `csr_pem` for `member` under its next generation; earlier
    /// generations are revoked.
    pub fn enroll(&self, member: &Member, csr_pem: &str, now: TimestampMs) -> Result<Enrolment, CoordinatorError> {
        let link = self.link()?;
        // One identity per robot: an id is the fleet's, not a store's.
        if let Member::Robot { robot, store } = member {
            let elsewhere = self.enrolled_robots()?.into_iter().find(|(r, s)| r == robot && s != store);
            if let Some((_, other)) = elsewhere {
                return Err(CoordinatorError::Conflict(format!(
                    "robot {robot} is enrolled in {other}: revoke it there first (coordinator robot revoke {robot}), or enrol with --replace to move it"
                )));
            }
        }
        let mut previous: Vec<CredentialRecord> = self.storage.credentials()?.into_iter().filter(|c| &c.member == member).collect();
        let generation = previous.iter().map(|c| c.generation).max().unwrap_or(0) + 1;
        let name = common_name(member, generation);
        let certificate_pem = link.pki.sign_request(csr_pem, &name)?;
        for old in previous.iter_mut().filter(|c| c.revoked_ms.is_none()) {
            old.revoked_ms = Some(now);
            self.storage.put_credential(old)?;
        }
        let record = CredentialRecord { member: member.clone(), generation, common_name: name, issued_ms: now, revoked_ms: None };
        self.storage.put_credential(&record)?;
        let endpoints = if matches!(member, Member::Site(_)) { link.chain_endpoints.clone() } else { link.endpoints.clone() };
        Ok(Enrolment { record, certificate_pem, ca_pem: link.pki.ca_pem().to_string(), endpoints })
    }

    /// Revokes every generation of `member`; how many were valid.
    pub fn revoke(&self, member: &Member, now: TimestampMs) -> Result<usize, CoordinatorError> {
        let mut revoked = 0;
        for mut c in self.storage.credentials()?.into_iter().filter(|c| &c.member == member && c.revoked_ms.is_none()) {
            c.revoked_ms = Some(now);
            self.storage.put_credential(&c)?;
            revoked += 1;
        }
        Ok(revoked)
    }

    /// Enrols `member` here, with a key made here, and writes its bundle to
    /// `dir` (the demo's robots, and `serve`'s own operator credential).
    pub fn enroll_into(&self, member: &Member, dir: &Path, now: TimestampMs) -> Result<Credentials, CoordinatorError> {
        let (csr, key) = pki::new_request()?;
        let enrolment = self.enroll(member, &csr, now)?;
        write_bundle(dir, &enrolment, &key)
    }

    /// The operator credential in `dir` if it is valid, else a new one.
    pub fn ensure_operator(&self, name: &AccessName, dir: &Path, now: TimestampMs) -> Result<Credentials, CoordinatorError> {
        let member = Member::Operator(name.clone());
        if let Ok(mut existing) = Credentials::load(dir) {
            let valid = self.storage.credentials()?.iter().any(|c| c.member == member && c.revoked_ms.is_none() && c.common_name == existing.info.common_name);
            let same_ca = std::fs::read_to_string(existing.ca()).ok().as_deref() == Some(self.link()?.pki.ca_pem());
            if valid && same_ca {
                // The tools on this host dial where the coordinator listens
                // now, not where an earlier start listened.
                let endpoints = &self.link()?.endpoints;
                if &existing.info.endpoints != endpoints {
                    existing.set_endpoints(endpoints.clone()).map_err(|e| CoordinatorError::Config(format!("{}: {e}", dir.display())))?;
                }
                return Ok(existing);
            }
        }
        self.enroll_into(&member, dir, now)
    }

    /// Appends to the audit log (a failure is logged, never fatal).
    pub fn audit(&self, who: &str, action: &str, outcome: &str, now: TimestampMs) {
        let entry = AuditEntry { seq: 0, at_ms: now, who: who.to_string(), action: action.to_string(), outcome: outcome.to_string() };
        if let Err(e) = self.storage.append_audit(entry) {
            tracing::error!(error = %e, "cannot append to the audit log");
        }
    }

    /// Answers an access request (`None` for any other request), and says
    /// whether the link's access control changed.
    pub fn handle(&self, request: &Request, now: TimestampMs) -> Option<(Reply, bool)> {
        let refused = |e: CoordinatorError| match e {
            CoordinatorError::Conflict(message) => Reply::Error { kind: ErrorKind::Conflict, message },
            e => Reply::Error { kind: ErrorKind::BadRequest, message: e.to_string() },
        };
        let stored = |e: skill_store::StorageError| Reply::Error { kind: ErrorKind::Internal, message: e.to_string() };
        let answer = match request {
            Request::Enroll { member, csr_pem } => match self.enroll(member, csr_pem, now) {
                Ok(e) => (Reply::Enrolled(e), true),
                Err(e) => (refused(e), false),
            },
            Request::Revoke(member) => match self.revoke(member, now) {
                Ok(0) => (Reply::Error { kind: ErrorKind::NotFound, message: format!("no valid credential for {member:?}") }, false),
                Ok(_) => (Reply::Done, true),
                Err(e) => (refused(e), false),
            },
            Request::ListCredentials => (self.storage.credentials().map_or_else(stored, Reply::Credentials), false),
            Request::IssueToken { name, role } => (self.tokens.issue(name.clone(), *role, now).map_or_else(stored, Reply::TokenIssued), false),
            Request::RevokeToken(name) => match self.tokens.revoke(name) {
                Ok(true) => (Reply::Done, false),
                Ok(false) => (Reply::Error { kind: ErrorKind::NotFound, message: format!("no token {name}") }, false),
                Err(e) => (stored(e), false),
            },
            Request::ListTokens => (Reply::Tokens(self.tokens.list()), false),
            Request::ListAudit { offset, limit } => (self.storage.audit(*offset, (*limit).min(MAX_AUDIT_PAGE)).map_or_else(stored, Reply::Audit), false),
            _ => return None,
        };
        Some(answer)
    }
}

/// Writes an enrolment and its private key as a credential bundle.
pub fn write_bundle(dir: &Path, enrolment: &Enrolment, key_pem: &str) -> Result<Credentials, CoordinatorError> {
    let identity = match &enrolment.record.member {
        Member::Robot { robot, store } => Identity::Robot { robot: robot.clone(), store: store.clone() },
        Member::Operator(name) => Identity::Operator { name: name.to_string() },
        Member::Site(site) => Identity::Site { site: site.clone() },
    };
    let info = BundleInfo { format: BUNDLE_FORMAT.into(), identity, common_name: enrolment.record.common_name.clone(), endpoints: enrolment.endpoints.clone() };
    Credentials::write(dir, &info, &enrolment.ca_pem, &enrolment.certificate_pem, key_pem)
        .map_err(|e| CoordinatorError::Config(format!("writing credentials to {}: {e}", dir.display())))
}
