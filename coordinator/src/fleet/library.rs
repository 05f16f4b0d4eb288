//! The program library: versions by shelf location, and bundle imports
//! checked whole before anything is stored.

use std::collections::BTreeMap;

use protocol::messages::coordinator_to_client::{ErrorKind, ImportCounts, ProgramSummary, Reply};
use protocol::{JobRecord, ShelfProgram, StoreId};

use super::{error, store_error, Fleet};

impl Fleet {
    /// The programs of the jobs run at one shelf location, newest first.
    pub(super) fn programs_at_shelf(&self, store: &StoreId, aisle: u16, bay: u16, board: u8) -> Reply {
        let mut here: Vec<&JobRecord> =
            self.jobs.values().filter(|r| &r.job.store == store && (r.job.shelf.aisle, r.job.shelf.bay, r.job.shelf.board) == (aisle, bay, board)).collect();
        here.sort_by_key(|r| std::cmp::Reverse((r.job.created_ms, r.job.id.clone())));
        let mut seen = std::collections::BTreeSet::new();
        let mut list = Vec::new();
        for record in here {
            let program = &record.job.program;
            if !seen.insert(program.id.clone()) {
                continue;
            }
            match self.storage.program(&program.id, program.version) {
                Ok(Some(p)) => list.push(ProgramSummary { id: p.id, latest_version: p.version, product: p.product.name, goal: p.goal }),
                Ok(None) => {}
                Err(e) => return store_error(e),
            }
        }
        Reply::Programs(list)
    }
    /// Why the library has no room for `new` program versions (each
    /// checked already to be the next of its program), if it has none:
    /// past `library_max_programs` distinct programs or
    /// `library_max_versions` versions of one.
    pub(super) fn library_refusal<'a>(&self, new: impl IntoIterator<Item = &'a ShelfProgram>) -> Option<Reply> {
        let existing = match self.storage.latest_programs() {
            Ok(existing) => existing,
            Err(e) => return Some(store_error(e)),
        };
        let mut ids: std::collections::BTreeSet<&protocol::ProgramId> = existing.iter().map(|p| &p.id).collect();
        let (max_programs, max_versions) = (self.rules.library_max_programs, self.rules.library_max_versions);
        for program in new {
            if program.version > max_versions {
                let why = format!(
                    "{}: program {} would have {} versions, at most {max_versions} (library_max_versions)",
                    program.reference(),
                    program.id,
                    program.version
                );
                return Some(error(ErrorKind::Conflict, why));
            }
            ids.insert(&program.id);
            if ids.len() > max_programs {
                return Some(error(
                    ErrorKind::Conflict,
                    format!("{}: the library holds {max_programs} programs, its most (library_max_programs)", program.reference()),
                ));
            }
        }
        None
    }

    /// Stores a bundle of programs, all or nothing.
    pub(super) fn import(&mut self, mut programs: Vec<ShelfProgram>) -> Reply {
        // Measured as the bundle's programs in compact JSON, so that a
        // bundle file within the bound passes whichever way it comes.
        let max_bytes = self.rules.library_max_bundle_bytes;
        let mut bytes = 0usize;
        for program in &programs {
            bytes += serde_json::to_vec(program).map_or(usize::MAX / 2, |json| json.len());
            if bytes > max_bytes {
                return error(ErrorKind::BadRequest, format!("the bundle's programs exceed {max_bytes} bytes (library_max_bundle_bytes); nothing imported"));
            }
        }
        programs.sort_by(|a, b| (&a.id, a.version).cmp(&(&b.id, b.version)));
        let mut fresh: Vec<&ShelfProgram> = Vec::new();
        let mut unchanged = 0u32;
        let mut next: BTreeMap<protocol::ProgramId, u32> = BTreeMap::new();
        for program in &programs {
            let existing = match self.storage.program(&program.id, program.version) {
                Ok(found) => found,
                Err(e) => return store_error(e),
            };
            match existing {
                Some(stored) if stored == *program => unchanged += 1,
                Some(_) => {
                    return error(ErrorKind::Conflict, format!("{} differs from the stored version; nothing imported", program.reference()));
                }
                None => {
                    let expected = match next.get(&program.id) {
                        Some(v) => *v,
                        None => match self.storage.latest_program(&program.id) {
                            Ok(latest) => latest.map_or(1, |p| p.version + 1),
                            Err(e) => return store_error(e),
                        },
                    };
                    if program.version != expected {
                        return error(ErrorKind::Conflict, format!("{}: the next version here is v{expected}; nothing imported", program.reference()));
                    }
                    next.insert(program.id.clone(), expected + 1);
                    fresh.push(program);
                }
            }
        }
        if let Some(refused) = self.library_refusal(fresh.iter().copied()) {
            return refused;
        }
        for program in &fresh {
            if let Err(e) = self.storage.put_program(program) {
                // Checked above; only a storage failure gets here.
                return store_error(e);
            }
            self.note_stored(program);
        }
        if let Err(e) = self.relearn_prior() {
            tracing::error!(error = %e, "cannot relearn the prior");
        }
        tracing::info!(stored = fresh.len(), unchanged, "programs imported");
        Reply::Imported(ImportCounts { stored: fresh.len() as u32, unchanged })
    }
}
