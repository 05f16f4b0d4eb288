//! Credential bundles: what a robot or an operator tool needs to join the
//! fleet link. A bundle is a folder the coordinator writes at enrolment:
//!
//! ```text
//! ca.crt      the fleet's certificate authority (trusted root)
//! cert.pem    this member's certificate, issued by the fleet CA
//! key.pem     its private key (mode 0600)
//! link.json   who it is, its certificate's common name and the endpoints
//! ```
//!
//! The link is mutual TLS: the coordinator's router and every member
//! present a certificate of the fleet CA, and the router's access control
//! admits each member to its own keys by its certificate's common name.

use std::path::{Path, PathBuf};

use protocol::{RobotId, StoreId};
use serde::{Deserialize, Serialize};

use crate::error::LinkError;

pub const CA_FILE: &str = "ca.crt";
pub const CERT_FILE: &str = "cert.pem";
pub const KEY_FILE: &str = "key.pem";
pub const INFO_FILE: &str = "link.json";
/// The format tag of `link.json`.
pub const BUNDLE_FORMAT: &str = "shelf-fleet-credentials/1";

/// Who a credential speaks for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Identity {
    /// One robot of one store: it may speak only on its own keys.
    Robot { robot: RobotId, store: StoreId },
    /// An operator tool: the coordinator's API.
    Operator { name: String },
    /// A site of a chain, on headquarters' chain router.
    Site { site: StoreId },
}

/// `link.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BundleInfo {
    pub format: String,
    pub identity: Identity,
    /// The certificate's common name (the router's access control matches it).
    pub common_name: String,
    /// The coordinator's TLS endpoints, e.g. `tls/127.0.0.1:7447`.
    pub endpoints: Vec<String>,
}

/// A loaded bundle: the files' paths and what `link.json` says.
#[derive(Debug, Clone, PartialEq)]
pub struct Credentials {
    pub dir: PathBuf,
    pub info: BundleInfo,
}

impl Credentials {
    pub fn ca(&self) -> PathBuf {
        self.dir.join(CA_FILE)
    }

    pub fn certificate(&self) -> PathBuf {
        self.dir.join(CERT_FILE)
    }

    pub fn private_key(&self) -> PathBuf {
        self.dir.join(KEY_FILE)
    }

    /// Reads the bundle in `dir`; a missing or malformed file is an error
    /// naming it.
    pub fn load(dir: &Path) -> Result<Self, LinkError> {
        let bad = |what: String| LinkError::Config(format!("credentials in {}: {what}", dir.display()));
        let info_path = dir.join(INFO_FILE);
        let text = std::fs::read_to_string(&info_path).map_err(|e| bad(format!("{INFO_FILE}: {e}")))?;
        let info: BundleInfo = serde_json::from_str(&text).map_err(|e| bad(format!("{INFO_FILE}: {e}")))?;
        if info.format != BUNDLE_FORMAT {
            return Err(bad(format!("{INFO_FILE} is {:?}, expected {BUNDLE_FORMAT:?}", info.format)));
        }
        for file in [CA_FILE, CERT_FILE, KEY_FILE] {
            if !dir.join(file).is_file() {
                return Err(bad(format!("{file} is missing")));
            }
        }
        Ok(Credentials { dir: dir.to_path_buf(), info })
    }

    /// Points the bundle at `endpoints` (the coordinator moved to another
    /// port), rewriting its `link.json`.
    pub fn set_endpoints(&mut self, endpoints: Vec<String>) -> std::io::Result<()> {
        self.info.endpoints = endpoints;
        std::fs::write(self.dir.join(INFO_FILE), serde_json::to_string_pretty(&self.info).expect("bundle info serializes"))
    }

    /// Writes a bundle into `dir` (created if needed); the private key is
    /// readable by its owner only.
    pub fn write(dir: &Path, info: &BundleInfo, ca_pem: &str, cert_pem: &str, key_pem: &str) -> std::io::Result<Credentials> {
        std::fs::create_dir_all(dir)?;
        write_private(&dir.join(KEY_FILE), key_pem)?;
        std::fs::write(dir.join(CA_FILE), ca_pem)?;
        std::fs::write(dir.join(CERT_FILE), cert_pem)?;
        std::fs::write(dir.join(INFO_FILE), serde_json::to_string_pretty(info).expect("bundle info serializes"))?;
        Ok(Credentials { dir: dir.to_path_buf(), info: info.clone() })
    }
}

/// Writes `text` to a new file only its owner can read (0600 on Unix).
pub fn write_private(path: &Path, text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let _ = std::fs::remove_file(path);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut file = options.open(path)?;
    file.write_all(text.as_bytes())?;
    file.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bundle_round_trips_and_its_key_is_private() {
        let dir = std::env::temp_dir().join(format!("fleet-link-creds-{}", std::process::id()));
        let info = BundleInfo {
            format: BUNDLE_FORMAT.into(),
            identity: Identity::Robot { robot: RobotId::new("fetch-1").unwrap(), store: StoreId::new("store-a").unwrap() },
            common_name: "robot.store-a.fetch-1.g1".into(),
            endpoints: vec!["tls/127.0.0.1:7447".into()],
        };
        let written = Credentials::write(&dir, &info, "ca", "cert", "key").unwrap();
        assert_eq!(Credentials::load(&dir).unwrap(), written);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            assert_eq!(std::fs::metadata(written.private_key()).unwrap().permissions().mode() & 0o777, 0o600);
        }
        std::fs::remove_file(dir.join(CERT_FILE)).unwrap();
        assert!(Credentials::load(&dir).unwrap_err().to_string().contains("cert.pem is missing"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
