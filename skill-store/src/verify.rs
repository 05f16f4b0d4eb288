//! Checking every record of a store: its checksum, and that it decodes to
//! a valid record of its tree. Used when a store opens and by
//! `coordinator store verify`.

use std::path::Path;

use protocol::{AuditEntry, CredentialRecord, RobotState, ShelfProgram, Validate};
use serde::de::DeserializeOwned;

use crate::access::StoredToken;
use crate::integrity::{self, Witness};
use crate::sled_store::read_generation;
use crate::{Result, StorageError};

/// Damaged records listed by name in a report; the rest are counted.
const LISTED_DAMAGE: usize = 20;

/// Decodes and validates one record body.
pub(crate) fn decode_body<T: DeserializeOwned + Validate>(body: &[u8]) -> std::result::Result<T, String> {
    let value: T = postcard::from_bytes(body).map_err(|e| e.to_string())?;
    value.validate().map_err(|e| e.to_string())?;
    Ok(value)
}

/// Every tree's record count and the damaged records found.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct RecordScan {
    /// (tree, records) for every tree of the store.
    pub trees: Vec<(String, u64)>,
    /// The first damaged records, as "tree/key: reason".
    pub damaged: Vec<String>,
    pub damaged_count: u64,
}

impl RecordScan {
    pub fn damage_summary(&self) -> String {
        let more = self.damaged_count.saturating_sub(self.damaged.len() as u64);
        let tail = if more > 0 { format!(" and {more} more") } else { String::new() };
        format!("{} damaged records: {}{tail}", self.damaged_count, self.damaged.join(", "))
    }

    fn note(&mut self, tree: &str, key: &[u8], reason: String) {
        self.damaged_count += 1;
        if self.damaged.len() < LISTED_DAMAGE {
            self.damaged.push(format!("{tree}/{}: {reason}", String::from_utf8_lossy(key)));
        }
    }
}

fn check_record(tree: &str, body: &[u8]) -> std::result::Result<(), String> {
    match tree {
        "jobs" => crate::legacy::decode_job(body).map(drop),
        "programs" => decode_body::<ShelfProgram>(body).map(drop),
        "reach" => decode_body::<protocol::ReachReport>(body).map(drop),
        "robots" => decode_body::<RobotState>(body).map(drop),
        "shelves" => crate::legacy::decode_shelf(body).map(drop),
        "shelf_history" => decode_body::<protocol::ShelfHistory>(body).map(drop),
        "layouts" => decode_body::<protocol::StoreLayout>(body).map(drop),
        "credentials" => decode_body::<CredentialRecord>(body).map(drop),
        "tokens" => decode_body::<StoredToken>(body).map(drop),
        "audit" => decode_body::<AuditEntry>(body).map(drop),
        "adopted" => decode_body::<protocol::ProgramRef>(body).map(drop),
        "siblings" => decode_body::<ShelfProgram>(body).map(drop),
        "site_counts" => decode_body::<protocol::messages::site_to_site::SiteCounts>(body).map(drop),
        _ => Ok(()),
    }
}

/// Reads every record of every tree. A panic inside sled on a damaged
/// file is reported as damage, not propagated.
pub(crate) fn scan_records(db: &sled::Db) -> RecordScan {
    let mut scan = RecordScan::default();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        for name in db.tree_names() {
            let name = String::from_utf8_lossy(&name).into_owned();
            if name == "__sled__default" || name == "meta" {
                continue;
            }
            let tree = match db.open_tree(&name) {
                Ok(t) => t,
                Err(e) => {
                    scan.note(&name, b"", format!("cannot open the tree: {e}"));
                    continue;
                }
            };
            let mut count = 0u64;
            for entry in tree.iter() {
                match entry {
                    Ok((key, value)) => {
                        count += 1;
                        if let Err(reason) = integrity::unseal(&value).and_then(|body| check_record(&name, body)) {
                            scan.note(&name, &key, reason);
                        }
                    }
                    Err(e) => {
                        scan.note(&name, b"", format!("cannot read: {e}"));
                        break;
                    }
                }
            }
            scan.trees.push((name, count));
        }
    }));
    if outcome.is_err() {
        scan.note("(sled)", b"", "sled failed while reading the database files".into());
    }
    scan
}

/// What `store verify` found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct VerifyReport {
    pub path: String,
    /// The generation the store holds.
    pub generation: Option<u64>,
    /// The generation its witness says was acknowledged.
    pub acknowledged: Option<u64>,
    pub records: RecordScan,
    /// Everything wrong, empty for a sound store.
    pub problems: Vec<String>,
}

impl VerifyReport {
    pub fn is_sound(&self) -> bool {
        self.problems.is_empty()
    }
}

/// Checks the store in `dir` (which must not be in use) without changing
/// it: every record's checksum and contents, and the generation against
/// its witness.
pub fn verify(dir: impl AsRef<Path>) -> Result<VerifyReport> {
    let dir = dir.as_ref();
    let path = dir.display().to_string();
    if !dir.is_dir() {
        return Err(StorageError::Open { path, reason: "no such folder".into() });
    }
    let db = match crate::sled_store::open_db(dir) {
        Err(StorageError::Open { reason, .. }) if reason.contains("in use") => {
            return Err(StorageError::Open {
                path,
                reason: format!("{reason}; a store in use can be checked through `store backup` and a verify of the restored backup"),
            })
        }
        other => other?,
    };
    let meta = db.open_tree("meta")?;
    let mut problems = Vec::new();
    match meta.get("format")? {
        Some(f) if f.as_ref() == crate::STORE_FORMAT.as_bytes() => {}
        Some(f) => problems.push(format!("not a shelf-fleet store (format {:?})", String::from_utf8_lossy(&f))),
        None => problems.push("no format marker: empty, foreign or damaged".into()),
    }
    let generation = read_generation(&meta)?;
    let witness = Witness::read_in(dir);
    problems.extend(integrity::generation_problem(generation, &witness, dir));
    let acknowledged = witness.ok().flatten();
    let records = scan_records(&db);
    if records.damaged_count > 0 {
        problems.push(records.damage_summary());
    }
    Ok(VerifyReport { path, generation, acknowledged, records, problems })
}
