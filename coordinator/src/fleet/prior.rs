//! The fleet's learned prior over arrangements: Table I, plus the goals of
//! the stored programs, recomputed on every upload and import.

use goal_inference::Prior;
use protocol::messages::coordinator_to_client::FleetPrior;
use skill_store::StorageError;

use super::Fleet;
use goal_inference::prior::FLEET_SPACE;

impl Fleet {
    /// Recomputes the fleet prior from the newest version of every stored
    /// program (each program counts once): see [`Prior::learned`].
    pub(super) fn relearn_prior(&mut self) -> Result<(), StorageError> {
        // Called whenever a program version was stored.
        self.changes.programs = true;
        let mut counts = vec![0u32; self.space.len()];
        let mut learned = 0u32;
        for program in self.storage.latest_programs()? {
            if let Some(i) = self.space.classify(&program.goal) {
                counts[i] += 1;
                learned += 1;
            }
        }
        let prior = Prior::learned(&self.table_i, &counts, self.rules.prior_strength).unwrap_or_else(|| self.table_i.clone());
        if learned != self.prior.programs_learned || self.prior.revision == 0 {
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
    /// The current fleet prior.
    pub fn prior(&self) -> &FleetPrior {
        &self.prior
    }
    /// The prior, once after each change, for publishing to the agents.
    pub fn take_prior_update(&mut self) -> Option<FleetPrior> {
        std::mem::take(&mut self.prior_changed).then(|| self.prior.clone())
    }
}
