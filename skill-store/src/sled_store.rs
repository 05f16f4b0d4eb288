//! The sled backend.
//!
//! On-disk format: tree `meta` holds `format` = [`STORE_FORMAT`] and
//! `generation` (u64 BE, bumped with every acknowledged write, see
//! [`crate::integrity`]); tree `programs` maps `<id> 0x00 <version u32 BE>`
//! to a postcard [`ShelfProgram`] (big-endian versions sort numerically,
//! and 0x00 cannot occur in an id, so one id's versions are one contiguous
//! range); trees `jobs` and `robots` map ids to postcard records, `shelves`
//! locations (store, aisle, bay, board) to shelf records, `shelf_history`
//! the same locations to their fill histories, `layouts`
//! store names to store layouts, `reach` program versions to the reach
//! checks they were taught with (the chain's trees: [`crate::sled_chain`]). Every
//! value starts with a one-byte record version (2: followed by the body's
//! CRC-32; 1: legacy, no checksum) so that the format can evolve.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use protocol::{JobId, JobRecord, ProgramId, ProgramRef, ReachReport, RobotId, RobotState, ShelfProgram, ShelfRecord, Validate};
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::integrity::{self, OpenVerdict, Witness};
use crate::verify;
use crate::{check_next_version, Result, Storage, StorageError};

// Acknowledged writes: one transaction each, made durable at once or in a
// group commit.
mod commit;

/// Written into every store; a database without it is foreign.
pub const STORE_FORMAT: &str = "shelf-fleet-store/1";
pub(crate) const GENERATION_KEY: &str = "generation";
/// sled's page cache (its default is 1 GiB): the coordinator keeps the
/// jobs it serves in memory, and the open check reads every record once,
/// which would otherwise fill the cache for good.
const SLED_CACHE_BYTES: u64 = 32 << 20;

/// How to open a store.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// Start on a store that is damaged or older than acknowledged
    /// (skipping damaged records) instead of refusing.
    pub accept_rollback: bool,
    /// A second witness of the acknowledged generation, outside the
    /// store's folder (another disk): a copy of an older folder put back
    /// whole is consistent with its own witness, not with this one.
    pub witness_dir: Option<PathBuf>,
}

/// One key's change in an acknowledged write: a value, or removal.
pub(crate) type Change = (Vec<u8>, Option<Vec<u8>>);

/// The witnesses of the durable generation, written after each flush.
struct Witnesses {
    first: Witness,
    /// The second witness, written after the first.
    second: Option<Witness>,
    /// The generation they hold: every write up to it is on disk.
    durable: u64,
}

/// What every handle on one store shares.
struct Shared {
    corrupt: AtomicU64,
    // Serializes read-check-write of program versions.
    program_lock: Mutex<()>,
    // Serializes applied writes, so generations follow commit order and a
    // backup sees no half-written state; holds the last applied generation.
    commit: Mutex<u64>,
    // Serializes flushes and witness writes (one flush covers every write
    // applied before it started: a group commit).
    witnesses: Mutex<Witnesses>,
    generation: AtomicU64,
    durable: AtomicU64,
}

/// A sled database in one folder. Cloning gives another handle on the
/// same store; [`SledStorage::group_commit`] one whose writes do not wait
/// for the disk.
#[derive(Clone)]
pub struct SledStorage {
    db: sled::Db,
    meta: sled::Tree,
    programs: sled::Tree,
    jobs: sled::Tree,
    robots: sled::Tree,
    shelves: sled::Tree,
    dir: PathBuf,
    shared: Arc<Shared>,
    verdict: OpenVerdict,
    /// Whether a write returns before it is flushed (see `group_commit`).
    deferred: bool,
}

impl SledStorage {
    /// Opens (or creates) the store in `dir`, refusing a damaged or rolled
    /// back one (see [`SledStorage::open_with`]).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(dir, OpenOptions::default())
    }

    /// Opens (or creates) the store in `dir`. A folder holding a corrupt
    /// database, a sled database of some other program, a record whose
    /// checksum fails or a store older than its witness is an error that
    /// says so, and nothing in it is changed, unless `options` accepts a
    /// rollback.
    pub fn open_with(dir: impl AsRef<Path>, options: OpenOptions) -> Result<Self> {
        let dir = dir.as_ref();
        let path = dir.display().to_string();
        let db = match open_db(dir) {
            Err(StorageError::Damaged { .. }) if options.accept_rollback => {
                set_snapshots_aside(dir)?;
                open_db(dir)?
            }
            other => other?,
        };
        let meta = db.open_tree("meta")?;
        let is_new = check_format(&db, &meta, &path)?;
        let stored = read_generation(&meta)?;
        let acknowledged = Witness::read_in(dir);
        let scan = verify::scan_records(&db);
        let mut problems = Vec::new();
        problems.extend(integrity::generation_problem(stored, &acknowledged, dir));
        // The second witness: missing is adopted (it is being set up); a
        // store older than it was put back from an older copy.
        let second = options.witness_dir.as_deref().map(|w| (w, Witness::read_in(w)));
        if let Some((w, seen)) = &second {
            match seen {
                Ok(Some(ack)) if stored.unwrap_or(0) < *ack => problems.push(format!(
                    "generation {} is older than the {ack} its second witness {} acknowledged: the folder was put back from an older copy (or replaced)",
                    stored.unwrap_or(0),
                    w.join(integrity::WITNESS_FILE).display()
                )),
                Ok(_) => {}
                Err(e) => problems.push(e.clone()),
            }
        }
        if !scan.damaged.is_empty() {
            problems.push(scan.damage_summary());
        }
        let generation = stored.unwrap_or(0);
        let restored = std::fs::read_to_string(dir.join(integrity::RESTORED_MARKER)).ok();
        let verdict = if !problems.is_empty() {
            if !options.accept_rollback {
                return Err(StorageError::Damaged { path, reason: problems.join("; ") });
            }
            OpenVerdict::RolledBack { store: generation, acknowledged: acknowledged.clone().ok().flatten(), skipped_records: scan.damaged_count }
        } else if let Some(from) = restored {
            OpenVerdict::Restored { from: from.trim().to_string(), generation }
        } else if is_new {
            OpenVerdict::Fresh
        } else if stored.is_none() {
            OpenVerdict::Adopted { generation }
        } else {
            OpenVerdict::Consistent { generation }
        };
        if is_new {
            meta.insert("format", STORE_FORMAT.as_bytes())?;
            db.flush()?;
        }
        let io = |e: std::io::Error| StorageError::Io(format!("{}: {e}", dir.join(integrity::WITNESS_FILE).display()));
        let mut witness = Witness::open(dir).map_err(io)?;
        if acknowledged.as_ref().ok().copied().flatten() != Some(generation) {
            witness.reset(generation).map_err(io)?;
        }
        let second = match second {
            None => None,
            Some((w, seen)) => {
                let io = |e: std::io::Error| StorageError::Io(format!("{}: {e}", w.join(integrity::WITNESS_FILE).display()));
                std::fs::create_dir_all(w).map_err(io)?;
                let mut second = Witness::open(w).map_err(io)?;
                if seen.ok().flatten() != Some(generation) {
                    second.reset(generation).map_err(io)?;
                }
                Some(second)
            }
        };
        if matches!(verdict, OpenVerdict::Restored { .. }) {
            let _ = std::fs::remove_file(dir.join(integrity::RESTORED_MARKER));
        }
        Ok(SledStorage {
            programs: db.open_tree("programs")?,
            jobs: db.open_tree("jobs")?,
            robots: db.open_tree("robots")?,
            shelves: db.open_tree("shelves")?,
            meta,
            db,
            dir: dir.to_path_buf(),
            shared: Arc::new(Shared {
                corrupt: AtomicU64::new(scan.damaged_count),
                program_lock: Mutex::new(()),
                commit: Mutex::new(generation),
                witnesses: Mutex::new(Witnesses { first: witness, second, durable: generation }),
                generation: AtomicU64::new(generation),
                durable: AtomicU64::new(generation),
            }),
            verdict,
            deferred: false,
        })
    }

    /// A handle on the same store whose acknowledged writes (programs,
    /// jobs, layouts, access records) return once applied, before they
    /// are on disk: the caller acknowledges them only once
    /// [`Storage::durable_generation`] has reached the write's generation,
    /// and has [`Storage::sync`] called meanwhile (the coordinator's
    /// writer thread does, one flush for every write since the last).
    pub fn group_commit(&self) -> SledStorage {
        SledStorage { deferred: true, ..self.clone() }
    }

    /// Jobs in the store, without reading them.
    pub fn job_count(&self) -> usize {
        self.jobs.len()
    }

    /// How the store compared with its witness when it was opened.
    pub fn verdict(&self) -> &OpenVerdict {
        &self.verdict
    }

    /// The store's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub(crate) fn db(&self) -> &sled::Db {
        &self.db
    }

    /// A tree of the store (opened on first use).
    pub(crate) fn tree(&self, name: &str) -> Result<sled::Tree> {
        Ok(self.db.open_tree(name)?)
    }

    pub(crate) fn program_key(id: &ProgramId, version: u32) -> Vec<u8> {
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
        let result = integrity::unseal(value).and_then(verify::decode_body::<T>);
        result.map_err(|reason| {
            self.shared.corrupt.fetch_add(1, Ordering::Relaxed);
            let key = String::from_utf8_lossy(key).into_owned();
            tracing::warn!(tree, key, reason, "corrupt record");
            StorageError::Corrupt { tree, key, reason }
        })
    }

    /// A job record, in today's layout or an earlier one.
    fn decode_job(&self, key: &[u8], value: &[u8]) -> Result<JobRecord> {
        integrity::unseal(value).and_then(crate::legacy::decode_job).map_err(|reason| {
            self.shared.corrupt.fetch_add(1, Ordering::Relaxed);
            let key = String::from_utf8_lossy(key).into_owned();
            tracing::warn!(tree = "jobs", key, reason, "corrupt record");
            StorageError::Corrupt { tree: "jobs", key, reason }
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
    integrity::seal(&postcard::to_stdvec(value).expect("records serialize"))
}

/// How long an open waits for a file lock a closing store still holds.
const LOCK_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// Opens sled, turning its errors and panics on damaged files into a
/// message that names the folder.
pub(crate) fn open_db(dir: &Path) -> Result<sled::Db> {
    let path = dir.display().to_string();
    if dir.exists() && !dir.is_dir() {
        return Err(StorageError::Open { path, reason: "not a folder".into() });
    }
    // sled panics on some corrupt files instead of returning an error;
    // contain it so the caller sees a clear message.
    let open = || std::panic::catch_unwind(|| sled::Config::new().path(dir).cache_capacity(SLED_CACHE_BYTES).open());
    let locked = |r: &std::thread::Result<sled::Result<sled::Db>>| matches!(r, Ok(Err(sled::Error::Io(e))) if e.kind() == std::io::ErrorKind::WouldBlock || e.to_string().contains("lock"));
    let mut opened = open();
    // A store just closed in this process lets go of its file lock when
    // sled's background flusher ends, a moment after the drop: the lock is
    // tried again for a short while before the store counts as in use.
    let waited = std::time::Instant::now();
    while locked(&opened) && waited.elapsed() < LOCK_WAIT {
        std::thread::sleep(std::time::Duration::from_millis(20));
        opened = open();
    }
    match opened {
        Err(_) => Err(StorageError::Damaged { path, reason: "sled cannot read its database files".into() }),
        Ok(Err(sled::Error::Corruption { .. })) => Err(StorageError::Damaged { path, reason: "sled found its database files corrupt".into() }),
        Ok(Err(sled::Error::Io(e))) if e.kind() == std::io::ErrorKind::WouldBlock || e.to_string().contains("lock") => {
            Err(StorageError::Open { path, reason: format!("{e}: the store is in use (a running coordinator?)") })
        }
        Ok(Err(e)) => Err(StorageError::Open { path, reason: e.to_string() }),
        Ok(Ok(db)) => Ok(db),
    }
}

/// Moves sled's snapshot files into `damaged-snapshots/` so that sled
/// rebuilds its state from the log (a rollback the operator accepted).
fn set_snapshots_aside(dir: &Path) -> Result<()> {
    let aside = dir.join("damaged-snapshots");
    let io = |e: std::io::Error| StorageError::Io(format!("setting snapshots of {} aside: {e}", dir.display()));
    std::fs::create_dir_all(&aside).map_err(io)?;
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name();
        if name.to_string_lossy().starts_with("snap.") {
            std::fs::rename(entry.path(), aside.join(&name)).map_err(io)?;
            tracing::warn!(file = %name.to_string_lossy(), "damaged sled snapshot set aside");
        }
    }
    Ok(())
}

/// Checks the format marker: `Ok(true)` for an empty folder (a new store,
/// marked once it is known to be sound), an error for a foreign database.
fn check_format(db: &sled::Db, meta: &sled::Tree, path: &str) -> Result<bool> {
    match meta.get("format")? {
        Some(found) if found.as_ref() == STORE_FORMAT.as_bytes() => Ok(false),
        Some(found) => Err(StorageError::Foreign { path: path.into(), found: format!("format {:?}", String::from_utf8_lossy(&found)) }),
        None => {
            let names: Vec<String> =
                db.tree_names().into_iter().map(|n| String::from_utf8_lossy(&n).into_owned()).filter(|n| n != "__sled__default" && n != "meta").collect();
            let has_records = names.iter().any(|n| db.open_tree(n).map(|t| !t.is_empty()).unwrap_or(true));
            if !db.is_empty() || has_records {
                return Err(StorageError::Foreign { path: path.into(), found: format!("no format marker; trees {names:?}") });
            }
            Ok(true)
        }
    }
}

pub(crate) fn read_generation(meta: &sled::Tree) -> Result<Option<u64>> {
    Ok(meta.get(GENERATION_KEY)?.and_then(|v| v.as_ref().try_into().ok().map(u64::from_be_bytes)))
}

impl Storage for SledStorage {
    fn put_program(&self, program: &ShelfProgram) -> Result<()> {
        program.validate()?;
        let _guard = self.shared.program_lock.lock().unwrap_or_else(|p| p.into_inner());
        let latest = self.latest_version_of(&program.id)?.map(|p| p.version);
        check_next_version(&program.id, latest, program.version)?;
        self.commit(&self.programs, &[(Self::program_key(&program.id, program.version), Some(encode(program)))])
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

    fn put_reach(&self, program: &ProgramRef, report: &ReachReport) -> Result<()> {
        report.validate()?;
        self.commit(&self.tree("reach")?, &[(Self::program_key(&program.id, program.version), Some(encode(report)))])
    }

    fn reach(&self, program: &ProgramRef) -> Result<Option<ReachReport>> {
        let key = Self::program_key(&program.id, program.version);
        match self.tree("reach")?.get(&key)? {
            Some(value) => Ok(Some(self.decode("reach", &key, &value)?)),
            None => Ok(None),
        }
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
        self.commit(&self.jobs, &[(record.job.id.as_str().as_bytes().to_vec(), Some(encode(record)))])
    }

    fn job(&self, id: &JobId) -> Result<Option<JobRecord>> {
        match self.jobs.get(id.as_str().as_bytes())? {
            Some(value) => Ok(Some(self.decode_job(id.as_str().as_bytes(), &value)?)),
            None => Ok(None),
        }
    }

    fn jobs(&self) -> Result<Vec<JobRecord>> {
        let mut out = Vec::new();
        for entry in self.jobs.iter() {
            let (key, value) = entry?;
            if let Ok(record) = self.decode_job(&key, &value) {
                out.push(record);
            }
        }
        Ok(out)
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

    fn put_shelf(&self, shelf: &ShelfRecord) -> Result<()> {
        shelf.validate()?;
        self.shelves.insert(shelf.id.key(), encode(shelf))?;
        Ok(())
    }

    fn remove_shelf(&self, id: &protocol::ShelfId) -> Result<()> {
        self.shelves.remove(id.key())?;
        self.tree("shelf_history")?.remove(id.key())?;
        Ok(())
    }

    fn put_shelf_history(&self, history: &protocol::ShelfHistory) -> Result<()> {
        history.validate()?;
        self.tree("shelf_history")?.insert(history.shelf.key(), encode(history))?;
        Ok(())
    }

    fn shelf_history(&self, id: &protocol::ShelfId) -> Result<Option<protocol::ShelfHistory>> {
        match self.tree("shelf_history")?.get(id.key())? {
            Some(value) => Ok(Some(self.decode("shelf_history", &id.key(), &value)?)),
            None => Ok(None),
        }
    }

    fn put_layout(&self, layout: &protocol::StoreLayout) -> Result<()> {
        layout.validate()?;
        self.commit(&self.tree("layouts")?, &[(layout.store.as_str().as_bytes().to_vec(), Some(encode(layout)))])
    }

    fn layouts(&self) -> Result<Vec<protocol::StoreLayout>> {
        self.decode_all("layouts", self.tree("layouts")?.iter())
    }

    fn shelves(&self) -> Result<Vec<ShelfRecord>> {
        let mut out = Vec::new();
        for entry in self.shelves.iter() {
            let (key, value) = entry?;
            let decoded = integrity::unseal(&value).and_then(crate::legacy::decode_shelf);
            match decoded {
                Ok(shelf) => out.push(shelf),
                Err(reason) => {
                    self.shared.corrupt.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(tree = "shelves", key = %String::from_utf8_lossy(&key), reason, "corrupt record");
                }
            }
        }
        Ok(out)
    }

    fn generation(&self) -> u64 {
        self.shared.generation.load(Ordering::Acquire)
    }

    fn durable_generation(&self) -> u64 {
        self.shared.durable.load(Ordering::Acquire)
    }

    fn sync(&self) -> Result<u64> {
        self.sync_through(self.generation())
    }

    fn size_on_disk(&self) -> u64 {
        self.db.size_on_disk().unwrap_or(0)
    }

    fn backup(&self, dest: &Path) -> Result<crate::BackupSummary> {
        self.backup_to(dest)
    }

    fn corrupt_records(&self) -> u64 {
        self.shared.corrupt.load(Ordering::Relaxed)
    }

    fn flush(&self) -> Result<()> {
        // Records written without a generation (robots, shelves), then the
        // group-committed writes with their witness.
        self.db.flush()?;
        self.sync().map(|_| ())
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
mod tests;
