//! The sled backend.
//!
//! On-disk format: tree `meta` holds `format` = [`STORE_FORMAT`]; tree
//! `programs` maps `<id> 0x00 <version u32 BE>` to a postcard
//! [`ShelfProgram`] (big-endian versions sort numerically, and 0x00 cannot
//! occur in an id, so one id's versions are one contiguous range); trees
//! `jobs` and `robots` map ids to postcard records. Every value starts with a
//! one-byte record version so that the format can evolve.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use protocol::{JobId, JobRecord, ProgramId, RobotId, RobotState, ShelfProgram, Validate};
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::{check_next_version, Result, Storage, StorageError};

/// Written into every store; a database without it is foreign.
pub const STORE_FORMAT: &str = "shelf-fleet-store/1";
const RECORD_VERSION: u8 = 1;

/// A sled database in one folder.
pub struct SledStorage {
    db: sled::Db,
    programs: sled::Tree,
    jobs: sled::Tree,
    robots: sled::Tree,
    corrupt: AtomicU64,
    // Serializes read-check-write of program versions.
    program_lock: std::sync::Mutex<()>,
}

impl SledStorage {
    /// Opens (or creates) the store in `dir`. A folder holding a corrupt
    /// database, or a sled database of some other program, is an error that
    /// says so; nothing in it is changed.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let path = dir.display().to_string();
        if dir.exists() && !dir.is_dir() {
            return Err(StorageError::Open { path, reason: "not a folder".into() });
        }
        // sled panics on some corrupt files instead of returning an error;
        // contain it so the caller sees a clear message.
        let db = std::panic::catch_unwind(|| sled::Config::new().path(dir).open())
            .map_err(|_| StorageError::Open { path: path.clone(), reason: "the database files are corrupt".into() })?
            .map_err(|e| StorageError::Open { path: path.clone(), reason: e.to_string() })?;
        let meta = db.open_tree("meta")?;
        match meta.get("format")? {
            Some(found) if found.as_ref() == STORE_FORMAT.as_bytes() => {}
            Some(found) => {
                return Err(StorageError::Foreign { path, found: format!("format {:?}", String::from_utf8_lossy(&found)) });
            }
            None => {
                let names: Vec<String> =
                    db.tree_names().into_iter().map(|n| String::from_utf8_lossy(&n).into_owned()).filter(|n| n != "__sled__default" && n != "meta").collect();
                if !db.is_empty() || !names.is_empty() {
                    return Err(StorageError::Foreign { path, found: format!("no format marker; trees {names:?}") });
                }
                meta.insert("format", STORE_FORMAT.as_bytes())?;
                db.flush()?;
            }
        }
        Ok(SledStorage {
            programs: db.open_tree("programs")?,
            jobs: db.open_tree("jobs")?,
            robots: db.open_tree("robots")?,
            db,
            corrupt: AtomicU64::new(0),
            program_lock: std::sync::Mutex::new(()),
        })
    }

    /// A tree of the store (opened on first use).
    pub(crate) fn tree(&self, name: &str) -> Result<sled::Tree> {
        Ok(self.db.open_tree(name)?)
    }

    /// Makes every write so far durable.
    pub(crate) fn flush_all(&self) -> Result<()> {
        self.db.flush()?;
        Ok(())
    }

    fn program_key(id: &ProgramId, version: u32) -> Vec<u8> {
        let mut key = Vec::with_capacity(id.as_str().len() + 5);
        key.extend_from_slice(id.as_str().as_bytes());
        key.push(0);
        key.extend_from_slice(&version.to_be_bytes());
        key
    }

    fn program_prefix(id: &ProgramId) -> Vec<u8> {
        let mut key = id.as_str().as_bytes().to_vec();
        key.push(0);
        key
    }

    /// Decodes one record; a corrupt one is counted, logged and reported.
    pub(crate) fn decode<T: DeserializeOwned + Validate>(&self, tree: &'static str, key: &[u8], value: &[u8]) -> Result<T> {
        let result = match value.split_first() {
            Some((&RECORD_VERSION, body)) => {
                postcard::from_bytes::<T>(body).map_err(|e| e.to_string()).and_then(|v| v.validate().map(|_| v).map_err(|e| e.to_string()))
            }
            Some((other, _)) => Err(format!("unknown record version {other}")),
            None => Err("empty record".into()),
        };
        result.map_err(|reason| {
            self.corrupt.fetch_add(1, Ordering::Relaxed);
            let key = String::from_utf8_lossy(key).into_owned();
            tracing::warn!(tree, key, reason, "corrupt record");
            StorageError::Corrupt { tree, key, reason }
        })
    }

    /// Listings skip corrupt records (counted and logged by `decode`) so that
    /// one bad record does not hide all the good ones.
    pub(crate) fn decode_all<T: DeserializeOwned + Validate>(
        &self,
        tree: &'static str,
        iter: impl Iterator<Item = sled::Result<(sled::IVec, sled::IVec)>>,
    ) -> Result<Vec<T>> {
        let mut out = Vec::new();
        for entry in iter {
            let (key, value) = entry?;
            if let Ok(v) = self.decode(tree, &key, &value) {
                out.push(v);
            }
        }
        Ok(out)
    }

    fn latest_version_of(&self, id: &ProgramId) -> Result<Option<ShelfProgram>> {
        match self.programs.scan_prefix(Self::program_prefix(id)).next_back() {
            Some(entry) => {
                let (key, value) = entry?;
                Ok(Some(self.decode("programs", &key, &value)?))
            }
            None => Ok(None),
        }
    }
}

pub(crate) fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    // Our record types always serialize (no unsupported serde features).
    postcard::to_extend(value, vec![RECORD_VERSION]).expect("records serialize")
}

impl Storage for SledStorage {
    fn put_program(&self, program: &ShelfProgram) -> Result<()> {
        program.validate()?;
        let _guard = self.program_lock.lock().unwrap_or_else(|p| p.into_inner());
        let latest = self.latest_version_of(&program.id)?.map(|p| p.version);
        check_next_version(&program.id, latest, program.version)?;
        self.programs.insert(Self::program_key(&program.id, program.version), encode(program))?;
        self.db.flush()?;
        Ok(())
    }

    fn program(&self, id: &ProgramId, version: u32) -> Result<Option<ShelfProgram>> {
        let key = Self::program_key(id, version);
        match self.programs.get(&key)? {
            Some(value) => Ok(Some(self.decode("programs", &key, &value)?)),
            None => Ok(None),
        }
    }

    fn latest_program(&self, id: &ProgramId) -> Result<Option<ShelfProgram>> {
        self.latest_version_of(id)
    }

    fn program_versions(&self, id: &ProgramId) -> Result<Vec<ShelfProgram>> {
        self.decode_all("programs", self.programs.scan_prefix(Self::program_prefix(id)))
    }

    fn latest_programs(&self) -> Result<Vec<ShelfProgram>> {
        let all: Vec<ShelfProgram> = self.decode_all("programs", self.programs.iter())?;
        let mut latest: Vec<ShelfProgram> = Vec::new();
        for program in all {
            // Keys are sorted by id then version, so the last of a run wins.
            match latest.last_mut() {
                Some(last) if last.id == program.id => *last = program,
                _ => latest.push(program),
            }
        }
        Ok(latest)
    }

    fn put_job(&self, record: &JobRecord) -> Result<()> {
        record.validate()?;
        self.jobs.insert(record.job.id.as_str().as_bytes(), encode(record))?;
        self.db.flush()?;
        Ok(())
    }

    fn job(&self, id: &JobId) -> Result<Option<JobRecord>> {
        match self.jobs.get(id.as_str().as_bytes())? {
            Some(value) => Ok(Some(self.decode("jobs", id.as_str().as_bytes(), &value)?)),
            None => Ok(None),
        }
    }

    fn jobs(&self) -> Result<Vec<JobRecord>> {
        self.decode_all("jobs", self.jobs.iter())
    }

    fn next_job_number(&self) -> Result<u64> {
        // sled's id generator persists in batches and never repeats after a
        // crash (it skips ahead on recovery).
        Ok(self.db.generate_id()? + 1)
    }

    fn put_robot(&self, state: &RobotState) -> Result<()> {
        state.validate()?;
        self.robots.insert(state.robot.as_str().as_bytes(), encode(state))?;
        Ok(())
    }

    fn robot(&self, id: &RobotId) -> Result<Option<RobotState>> {
        match self.robots.get(id.as_str().as_bytes())? {
            Some(value) => Ok(Some(self.decode("robots", id.as_str().as_bytes(), &value)?)),
            None => Ok(None),
        }
    }

    fn robots(&self) -> Result<Vec<RobotState>> {
        self.decode_all("robots", self.robots.iter())
    }

    fn corrupt_records(&self) -> u64 {
        self.corrupt.load(Ordering::Relaxed)
    }

    fn flush(&self) -> Result<()> {
        self.db.flush()?;
        Ok(())
    }
}

#[cfg(test)]
impl SledStorage {
    /// Writes raw bytes under a job key, to test corrupt-record handling.
    pub(crate) fn put_raw_job(&self, key: &str, value: &[u8]) {
        self.jobs.insert(key.as_bytes(), value).unwrap();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrupt_records_are_skipped_counted_and_reported() {
        let dir = tempfile::tempdir().unwrap();
        let store = SledStorage::open(dir.path()).unwrap();
        store.put_raw_job("job-bad", b"\x01\xff\xff\xff");
        store.put_raw_job("job-old", b"\x07abc");
        assert!(store.jobs().unwrap().is_empty());
        assert_eq!(store.corrupt_records(), 2);
        let err = store.job(&JobId::new("job-bad").unwrap()).unwrap_err();
        assert!(matches!(err, StorageError::Corrupt { tree: "jobs", .. }), "{err}");
    }
}
