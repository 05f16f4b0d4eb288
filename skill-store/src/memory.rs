//! The in-memory backend.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use protocol::{
    AccessName, AuditEntry, AuditPage, CredentialRecord, JobId, JobRecord, ProgramId, ProgramRef, ReachReport, RobotId, RobotState, ShelfProgram, ShelfRecord,
    Validate,
};

use crate::access::{credential_key, AccessStorage, StoredToken, MAX_AUDIT_ENTRIES};
use crate::chain::ChainStorage;
use crate::{check_next_version, Result, Storage};
use protocol::messages::site_to_site::SiteCounts;

#[derive(Default)]
struct Tables {
    programs: BTreeMap<ProgramId, Vec<ShelfProgram>>,
    jobs: BTreeMap<JobId, JobRecord>,
    robots: BTreeMap<RobotId, RobotState>,
    shelves: BTreeMap<Vec<u8>, ShelfRecord>,
    layouts: BTreeMap<protocol::StoreId, protocol::StoreLayout>,
    shelf_history: BTreeMap<Vec<u8>, protocol::ShelfHistory>,
    reach: BTreeMap<ProgramRef, ReachReport>,
    credentials: BTreeMap<Vec<u8>, CredentialRecord>,
    tokens: BTreeMap<AccessName, StoredToken>,
    audit: std::collections::VecDeque<AuditEntry>,
    audit_seq: u64,
    adopted: std::collections::BTreeSet<ProgramRef>,
    siblings: BTreeMap<(ProgramRef, [u8; 32]), ShelfProgram>,
    site_counts: BTreeMap<protocol::StoreId, SiteCounts>,
}

/// Keeps everything in process memory; lost on exit.
#[derive(Default)]
pub struct MemoryStorage {
    tables: Mutex<Tables>,
    job_counter: AtomicU64,
    generation: AtomicU64,
}

impl MemoryStorage {
    pub fn new() -> Self {
        Self::default()
    }

    fn tables(&self) -> std::sync::MutexGuard<'_, Tables> {
        // A panic while holding the lock leaves plain data behind; keep going.
        self.tables.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

impl Storage for MemoryStorage {
    fn put_program(&self, program: &ShelfProgram) -> Result<()> {
        program.validate()?;
        let mut tables = self.tables();
        let versions = tables.programs.entry(program.id.clone()).or_default();
        check_next_version(&program.id, versions.last().map(|p| p.version), program.version)?;
        versions.push(program.clone());
        self.generation.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn program(&self, id: &ProgramId, version: u32) -> Result<Option<ShelfProgram>> {
        Ok(self.tables().programs.get(id).and_then(|v| v.iter().find(|p| p.version == version).cloned()))
    }

    fn latest_program(&self, id: &ProgramId) -> Result<Option<ShelfProgram>> {
        Ok(self.tables().programs.get(id).and_then(|v| v.last().cloned()))
    }

    fn program_versions(&self, id: &ProgramId) -> Result<Vec<ShelfProgram>> {
        Ok(self.tables().programs.get(id).cloned().unwrap_or_default())
    }

    fn put_reach(&self, program: &ProgramRef, report: &ReachReport) -> Result<()> {
        report.validate()?;
        self.tables().reach.insert(program.clone(), report.clone());
        self.generation.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn reach(&self, program: &ProgramRef) -> Result<Option<ReachReport>> {
        Ok(self.tables().reach.get(program).cloned())
    }

    fn latest_programs(&self) -> Result<Vec<ShelfProgram>> {
        Ok(self.tables().programs.values().filter_map(|v| v.last().cloned()).collect())
    }

    fn put_job(&self, record: &JobRecord) -> Result<()> {
        record.validate()?;
        self.tables().jobs.insert(record.job.id.clone(), record.clone());
        self.generation.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn job(&self, id: &JobId) -> Result<Option<JobRecord>> {
        Ok(self.tables().jobs.get(id).cloned())
    }

    fn jobs(&self) -> Result<Vec<JobRecord>> {
        Ok(self.tables().jobs.values().cloned().collect())
    }

    fn next_job_number(&self) -> Result<u64> {
        Ok(self.job_counter.fetch_add(1, Ordering::Relaxed) + 1)
    }

    fn put_robot(&self, state: &RobotState) -> Result<()> {
        state.validate()?;
        self.tables().robots.insert(state.robot.clone(), state.clone());
        Ok(())
    }

    fn robot(&self, id: &RobotId) -> Result<Option<RobotState>> {
        Ok(self.tables().robots.get(id).cloned())
    }

    fn robots(&self) -> Result<Vec<RobotState>> {
        Ok(self.tables().robots.values().cloned().collect())
    }

    fn put_shelf(&self, shelf: &ShelfRecord) -> Result<()> {
        shelf.validate()?;
        self.tables().shelves.insert(shelf.id.key(), shelf.clone());
        Ok(())
    }

    fn shelves(&self) -> Result<Vec<ShelfRecord>> {
        Ok(self.tables().shelves.values().cloned().collect())
    }

    fn remove_shelf(&self, id: &protocol::ShelfId) -> Result<()> {
        let mut tables = self.tables();
        tables.shelves.remove(&id.key());
        tables.shelf_history.remove(&id.key());
        Ok(())
    }

    fn put_shelf_history(&self, history: &protocol::ShelfHistory) -> Result<()> {
        history.validate()?;
        self.tables().shelf_history.insert(history.shelf.key(), history.clone());
        Ok(())
    }

    fn shelf_history(&self, id: &protocol::ShelfId) -> Result<Option<protocol::ShelfHistory>> {
        Ok(self.tables().shelf_history.get(&id.key()).cloned())
    }

    fn put_layout(&self, layout: &protocol::StoreLayout) -> Result<()> {
        layout.validate()?;
        self.tables().layouts.insert(layout.store.clone(), layout.clone());
        self.generation.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn layouts(&self) -> Result<Vec<protocol::StoreLayout>> {
        Ok(self.tables().layouts.values().cloned().collect())
    }

    fn generation(&self) -> u64 {
        self.generation.load(Ordering::Relaxed)
    }

    fn size_on_disk(&self) -> u64 {
        0
    }

    fn corrupt_records(&self) -> u64 {
        0
    }

    fn flush(&self) -> Result<()> {
        Ok(())
    }
}

impl AccessStorage for MemoryStorage {
    fn put_credential(&self, record: &CredentialRecord) -> Result<()> {
        record.validate()?;
        self.tables().credentials.insert(credential_key(record), record.clone());
        Ok(())
    }

    fn credentials(&self) -> Result<Vec<CredentialRecord>> {
        Ok(self.tables().credentials.values().cloned().collect())
    }

    fn put_token(&self, token: &StoredToken) -> Result<()> {
        token.validate()?;
        self.tables().tokens.insert(token.info.name.clone(), token.clone());
        Ok(())
    }

    fn delete_token(&self, name: &AccessName) -> Result<bool> {
        Ok(self.tables().tokens.remove(name).is_some())
    }

    fn tokens(&self) -> Result<Vec<StoredToken>> {
        Ok(self.tables().tokens.values().cloned().collect())
    }

    fn append_audit(&self, mut entry: AuditEntry) -> Result<u64> {
        let mut tables = self.tables();
        tables.audit_seq += 1;
        entry.seq = tables.audit_seq;
        tables.audit.push_back(entry);
        while tables.audit.len() as u64 > MAX_AUDIT_ENTRIES {
            tables.audit.pop_front();
        }
        Ok(tables.audit_seq)
    }

    fn audit(&self, offset: u64, limit: u32) -> Result<AuditPage> {
        let tables = self.tables();
        let entries = tables.audit.iter().rev().skip(offset as usize).take(limit as usize).cloned().collect();
        Ok(AuditPage { total: tables.audit.len() as u64, entries })
    }
}

impl ChainStorage for MemoryStorage {
    fn adopt_program(&self, program: &ShelfProgram) -> Result<()> {
        self.put_program(program)?;
        self.tables().adopted.insert(program.reference());
        Ok(())
    }

    fn adopted_programs(&self) -> Result<Vec<ProgramRef>> {
        Ok(self.tables().adopted.iter().cloned().collect())
    }

    fn put_sibling(&self, program: &ShelfProgram, digest: &[u8; 32]) -> Result<()> {
        program.validate()?;
        self.tables().siblings.insert((program.reference(), *digest), program.clone());
        self.generation.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn siblings(&self) -> Result<Vec<ShelfProgram>> {
        Ok(self.tables().siblings.values().cloned().collect())
    }

    fn put_site_counts(&self, counts: &SiteCounts) -> Result<()> {
        counts.validate()?;
        self.tables().site_counts.insert(counts.site.clone(), counts.clone());
        self.generation.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn site_counts(&self) -> Result<Vec<SiteCounts>> {
        Ok(self.tables().site_counts.values().cloned().collect())
    }
}
