//! The fleet's learned prior over arrangements: Table I, plus the goals of
//! the stored programs, recomputed on every upload and import.

use goal_inference::Prior;
use protocol::messages::coordinator_to_client::FleetPrior;
use protocol::ShelfProgram;
use skill_store::StorageError;

use super::Fleet;
use goal_inference::prior::FLEET_SPACE;

impl Fleet {
    /// Recomputes the fleet prior: Table I plus the chain's counts, which
    /// are this site's own (the newest version of every program confirmed
    /// here, each program once; versions adopted from other sites are
    /// theirs to count) and every other site's newest: see
    /// [`Prior::learned`]. A coordinator outside a chain counts every
    /// program it holds.
    pub(super) fn relearn_prior(&mut self) -> Result<(), StorageError> {
        // Called whenever a program version was stored.
        self.changes.programs = true;
        let mut own = vec![0u32; self.space.len()];
        for latest in self.storage.latest_programs()? {
            let Some(program) = self.newest_own_version(latest)? else { continue };
            if let Some(i) = self.space.classify(&program.goal) {
                own[i] += 1;
            }
        }
        // This site's own counts join the chain's; the sum is over every
        // site's newest, this one's included.
        self.set_own_counts(own);
        let counts = self.chain_counts_total();
        let learned = counts.iter().fold(0u32, |sum, c| sum.saturating_add(*c));
        let prior = Prior::learned(&self.table_i, &counts, self.rules.prior_strength).unwrap_or_else(|| self.table_i.clone());
        if learned != self.prior.programs_learned || prior.probabilities() != self.prior.probabilities.as_slice() || self.prior.revision == 0 {
            self.prior = FleetPrior {
                revision: self.prior.revision + 1,
                space: FLEET_SPACE.into(),
                probabilities: prior.probabilities().to_vec(),
                programs_learned: learned,
            };
            self.prior_changed = true;
        }
        Ok(())
    }

    /// The newest version of `latest`'s program made here (not adopted).
    fn newest_own_version(&self, latest: ShelfProgram) -> Result<Option<ShelfProgram>, StorageError> {
        if !self.chain.is_adopted(&latest.reference()) {
            return Ok(Some(latest));
        }
        for version in (1..latest.version).rev() {
            if let Some(program) = self.storage.program(&latest.id, version)? {
                if !self.chain.is_adopted(&program.reference()) {
                    return Ok(Some(program));
                }
            }
        }
        Ok(None)
    }
    /// The current fleet prior.
    pub fn prior(&self) -> &FleetPrior {
        &self.prior
    }
    /// The prior, once after each change, for publishing to the agents.
    pub fn take_prior_update(&mut self) -> Option<FleetPrior> {
        std::mem::take(&mut self.prior_changed).then(|| self.prior.clone())
    }
}
