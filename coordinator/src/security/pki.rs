//! The fleet's own certificate authority (rcgen, ECDSA P-256): created on
//! the coordinator's first secured start in `DATA/pki/`, its private key
//! readable by the coordinator's user only (0600). It issues the router's
//! certificate (every start, for the configured host names) and one
//! certificate per link member, signing a request whose key never leaves
//! the member.
//!
//! A member certificate's serial number is derived from its common name
//! (which names the member and its generation, so it is never issued
//! twice): the revocation list ([`Pki::write_revocation_list`]) can then be
//! written from the credential records alone, without keeping certificates.

use std::path::{Path, PathBuf};

use fleet_link::credentials::write_private;
use rcgen::{
    BasicConstraints, CertificateParams, CertificateRevocationListParams, CertificateSigningRequestParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer,
    KeyIdMethod, KeyPair, KeyUsagePurpose, RevokedCertParams, SerialNumber,
};
use sha2::{Digest, Sha256};

use crate::error::CoordinatorError;
use protocol::TimestampMs;

const CA_CERT: &str = "ca.crt";
const CA_KEY: &str = "ca.key";
const ROUTER_CERT: &str = "router.crt";
const ROUTER_KEY: &str = "router.key";
const REVOCATION_LIST: &str = "revoked.crl";
/// The router certificate's common name.
pub const ROUTER_NAME: &str = "shelf-fleet-coordinator";

fn pki_error(what: impl std::fmt::Display) -> CoordinatorError {
    CoordinatorError::Config(format!("pki: {what}"))
}

/// The CA and the router's credentials in one folder.
pub struct Pki {
    dir: PathBuf,
    ca_pem: String,
    issuer: Issuer<'static, KeyPair>,
}

impl Pki {
    /// Loads the CA from `dir`, or creates it there on first use.
    pub fn load_or_create(dir: &Path) -> Result<Self, CoordinatorError> {
        std::fs::create_dir_all(dir).map_err(|e| pki_error(format!("{}: {e}", dir.display())))?;
        let (cert_path, key_path) = (dir.join(CA_CERT), dir.join(CA_KEY));
        if !cert_path.exists() {
            let key = KeyPair::generate().map_err(pki_error)?;
            let mut params = CertificateParams::new(Vec::<String>::new()).map_err(pki_error)?;
            params.distinguished_name.push(DnType::CommonName, "shelf-fleet CA");
            params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
            params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
            params.not_before = rcgen::date_time_ymd(2024, 1, 1);
            params.not_after = rcgen::date_time_ymd(2050, 1, 1);
            let cert = params.self_signed(&key).map_err(pki_error)?;
            write_private(&key_path, &key.serialize_pem()).map_err(|e| pki_error(format!("{}: {e}", key_path.display())))?;
            std::fs::write(&cert_path, cert.pem()).map_err(|e| pki_error(format!("{}: {e}", cert_path.display())))?;
            tracing::info!(dir = %dir.display(), "fleet certificate authority created");
        }
        let read = |p: &Path| std::fs::read_to_string(p).map_err(|e| pki_error(format!("{}: {e}", p.display())));
        let ca_pem = read(&cert_path)?;
        let key = KeyPair::from_pem(&read(&key_path)?).map_err(|e| pki_error(format!("{}: {e}", key_path.display())))?;
        let issuer = Issuer::from_ca_cert_pem(&ca_pem, key).map_err(|e| pki_error(format!("{}: {e}", cert_path.display())))?;
        Ok(Pki { dir: dir.to_path_buf(), ca_pem, issuer })
    }

    pub fn ca_pem(&self) -> &str {
        &self.ca_pem
    }

    pub fn ca_path(&self) -> PathBuf {
        self.dir.join(CA_CERT)
    }

    /// Issues the router's certificate for `names` (host names and IP
    /// addresses members dial), and returns its (certificate, key) paths.
    pub fn router_credentials(&self, names: &[String]) -> Result<(PathBuf, PathBuf), CoordinatorError> {
        let key = KeyPair::generate().map_err(pki_error)?;
        let mut params = member_params(ROUTER_NAME, names)?;
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let cert = params.signed_by(&key, &self.issuer).map_err(pki_error)?;
        let (cert_path, key_path) = (self.dir.join(ROUTER_CERT), self.dir.join(ROUTER_KEY));
        write_private(&key_path, &key.serialize_pem()).map_err(|e| pki_error(format!("{}: {e}", key_path.display())))?;
        std::fs::write(&cert_path, cert.pem()).map_err(|e| pki_error(format!("{}: {e}", cert_path.display())))?;
        Ok((cert_path, key_path))
    }

    /// Signs a member's certificate request as `common_name`: the subject
    /// and extensions are ours, only the request's public key is kept.
    pub fn sign_request(&self, csr_pem: &str, common_name: &str) -> Result<String, CoordinatorError> {
        let mut csr = CertificateSigningRequestParams::from_pem(csr_pem).map_err(|e| pki_error(format!("certificate request: {e}")))?;
        csr.params = member_params(common_name, &[])?;
        csr.params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth];
        csr.params.serial_number = Some(member_serial(common_name));
        Ok(csr.signed_by(&self.issuer).map_err(pki_error)?.pem())
    }

    /// Writes the CA's revocation list naming the member certificates
    /// `revoked` (common name, revocation time), and returns its path. The
    /// router's TLS listener refuses their handshakes.
    pub fn write_revocation_list(&self, revoked: &[(&str, TimestampMs)], now: TimestampMs) -> Result<PathBuf, CoordinatorError> {
        let at = |ms: TimestampMs| time::OffsetDateTime::from_unix_timestamp((ms / 1000) as i64).map_err(pki_error);
        let this_update = at(now)?;
        let revoked_certs = revoked
            .iter()
            .map(|(name, when)| {
                Ok(RevokedCertParams { serial_number: member_serial(name), revocation_time: at(*when)?, reason_code: None, invalidity_date: None })
            })
            .collect::<Result<Vec<_>, CoordinatorError>>()?;
        let params = CertificateRevocationListParams {
            this_update,
            // Rewritten on every change and every start; the verifier does
            // not enforce the date, members never fetch the list.
            next_update: this_update + time::Duration::days(365),
            crl_number: SerialNumber::from((now / 1000).max(1)),
            issuing_distribution_point: None,
            revoked_certs,
            key_identifier_method: KeyIdMethod::Sha256,
        };
        let list = params.signed_by(&self.issuer).map_err(pki_error)?;
        let path = self.dir.join(REVOCATION_LIST);
        let temporary = self.dir.join(format!("{REVOCATION_LIST}.new"));
        std::fs::write(&temporary, list.pem().map_err(pki_error)?).map_err(|e| pki_error(format!("{}: {e}", temporary.display())))?;
        std::fs::rename(&temporary, &path).map_err(|e| pki_error(format!("{}: {e}", path.display())))?;
        Ok(path)
    }
}

/// The serial number of the member certificate named `common_name`: 16
/// bytes of its SHA-256, positive.
fn member_serial(common_name: &str) -> SerialNumber {
    let digest = Sha256::digest(format!("shelf-fleet member {common_name}").as_bytes());
    let mut bytes = digest[..16].to_vec();
    bytes[0] &= 0x7f;
    bytes[0] |= 0x01 << 6;
    SerialNumber::from_slice(&bytes)
}

/// The parameters of a member certificate (leaf, digital signature).
fn member_params(common_name: &str, names: &[String]) -> Result<CertificateParams, CoordinatorError> {
    let mut params = CertificateParams::new(names.to_vec()).map_err(pki_error)?;
    params.distinguished_name.push(DnType::CommonName, common_name);
    params.is_ca = IsCa::ExplicitNoCa;
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
    params.not_before = rcgen::date_time_ymd(2024, 1, 1);
    params.not_after = rcgen::date_time_ymd(2050, 1, 1);
    Ok(params)
}

/// A new key pair and a certificate request for it (the member's side of
/// enrolment): (request PEM, private key PEM).
pub fn new_request() -> Result<(String, String), CoordinatorError> {
    let key = KeyPair::generate().map_err(pki_error)?;
    let params = CertificateParams::new(Vec::<String>::new()).map_err(pki_error)?;
    let csr = params.serialize_request(&key).map_err(pki_error)?;
    Ok((csr.pem().map_err(pki_error)?, key.serialize_pem()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ca_is_created_once_with_a_private_key_and_signs_requests() {
        let dir = tempfile::tempdir().unwrap();
        let pki = Pki::load_or_create(dir.path()).unwrap();
        let again = Pki::load_or_create(dir.path()).unwrap();
        assert_eq!(pki.ca_pem(), again.ca_pem(), "the CA is kept");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(dir.path().join(CA_KEY)).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600);
        }
        let (csr, _key) = new_request().unwrap();
        let cert = pki.sign_request(&csr, "robot.store-a.fetch-1.g1").unwrap();
        assert!(cert.starts_with("-----BEGIN CERTIFICATE-----"));
        assert!(pki.sign_request("-----BEGIN CERTIFICATE REQUEST-----\nnot base64\n-----END CERTIFICATE REQUEST-----", "x").is_err());
        pki.router_credentials(&["localhost".into(), "127.0.0.1".into()]).unwrap();
    }
}
