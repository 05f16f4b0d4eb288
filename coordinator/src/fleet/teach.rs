//! Goals taught on the dashboard become program versions: the rule that
//! picks the version, keeps a revised program's actions and refuses a
//! program for another product lives here, not in the HTTP handler.

use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::{ActionOrigin, ActionSource, TaughtGoal, TimestampMs};

use super::{error, store_error, Fleet};

impl Fleet {
    /// Stores `taught` as the next version of its program.
    pub(super) fn store_taught(&mut self, taught: TaughtGoal, now: TimestampMs) -> Reply {
        let previous = match self.storage.latest_program(&taught.program) {
            Ok(previous) => previous,
            Err(e) => return store_error(e),
        };
        if let Some(why) = previous.as_ref().and_then(|p| p.refuses_revision_for(&taught.product)) {
            return error(ErrorKind::Conflict, why);
        }
        let mut reach = taught.reach.clone();
        let program = taught.into_version(previous.as_ref(), now);
        if let Some(refused) = self.library_refusal([&program]) {
            return refused;
        }
        // Where each of the stored program's actions comes from: a taught
        // one as the robot said, one kept from the earlier version as
        // demonstrated for the program.
        reach.actions = program
            .actions
            .iter()
            .map(|a| ActionOrigin {
                name: a.name.clone(),
                source: reach.actions.iter().find(|t| t.name == a.name).map_or(ActionSource::Demonstrated, |t| t.source),
            })
            .collect();
        match self.storage.put_program(&program) {
            Ok(()) => {
                self.note_stored(&program);
                if let Err(e) = self.storage.put_reach(&program.reference(), &reach) {
                    tracing::error!(program = %program.reference(), error = %e, "the reach check of a taught program was not kept");
                }
                tracing::info!(program = %program.reference(), robot = %program.provenance.robot, reach = %reach.summary(), "taught program stored");
                if let Err(e) = self.relearn_prior() {
                    tracing::error!(error = %e, "cannot relearn the prior");
                }
                Reply::ProgramStored(program.reference())
            }
            Err(e) => store_error(e),
        }
    }
}
