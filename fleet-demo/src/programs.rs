//! The demo's sample programs, taught with the robot's own actions, and
//! how a demo run on a kept data folder reuses or refreshes them.

use std::time::Duration;

use fleet_link::LinkError;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::ErrorKind;
use protocol::*;

/// The stores of the demo.
pub const STORES: [&str; 2] = ["store-a", "store-b"];

/// Aisles of each demo store.
pub const DEMO_AISLES: u16 = 5;
/// Boards of each bay: the jobs restock board 2, at the robot's working
/// height.
pub const DEMO_BOARDS: u8 = 3;

/// A demo store's layout: [`DEMO_AISLES`] aisles of standard gondolas,
/// with bays enough for `jobs` (the demo puts five jobs per bay row).
pub fn demo_layout(store: &str, jobs: usize) -> StoreLayout {
    let bays = u16::try_from(jobs.div_ceil(usize::from(DEMO_AISLES))).unwrap_or(u16::MAX).clamp(4, 200);
    StoreLayout::uniform(StoreId::new(store).expect("valid id"), DEMO_AISLES, bays, DEMO_BOARDS, ShelfGeometry::default())
}

/// The two sample programs of the demo: tin cans stacked two high, rows to
/// the shelf's depth (Table II-like), and cereal boxes in a spaced row.
pub fn sample_programs() -> Vec<ShelfProgram> {
    let provenance = Provenance {
        robot: RobotId::new("fetch-1").expect("valid id"),
        store: StoreId::new(STORES[0]).expect("valid id"),
        taught_at_ms: now_ms(),
        parent_version: None,
    };
    let program = |id: &str, product: Product, goal: Arrangement| ShelfProgram {
        id: ProgramId::new(id).expect("valid id"),
        version: 1,
        actions: robot_agent::motion::actions::taught_goal_actions(&product, &goal),
        product,
        goal,
        provenance: provenance.clone(),
    };
    vec![
        program("tin-cans", Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).expect("valid product"), robot_sim::demo_tin_cans()),
        program(
            "cereal-boxes",
            Product::new("cereal box", Shape::Box, 0.19, 0.07, 0.28).expect("valid product"),
            Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap(0.01), label: LabelOrientation::Front, ..Arrangement::default() },
        ),
    ]
}

/// Uploads `program` unless a version with that id already exists (a demo
/// run on a kept data folder reuses what it taught before, and what users
/// taught since). A stored version with the same product and goal but
/// actions of an older release gets a new version with today's actions:
/// its poses were made for another gripper model and no longer plan.
pub async fn ensure_program(session: &zenoh::Session, program: &ShelfProgram) -> Result<ProgramRef, LinkError> {
    let timeout = Duration::from_secs(5);
    let mut program = program.clone();
    match fleet_link::request::<ShelfProgram>(session, &Request::GetProgram { id: program.id.clone(), version: None }, timeout).await {
        Ok(existing) => {
            let Some(refreshed) = refreshed_sample(&existing, &program) else { return Ok(existing.reference()) };
            tracing::info!(program = %existing.reference(), "the stored demo program has an older release's actions: storing a new version");
            program = refreshed;
        }
        Err(LinkError::Refused { kind: ErrorKind::NotFound, .. }) => {}
        Err(e) => return Err(e),
    }
    fleet_link::request::<ProgramRef>(session, &Request::UploadProgram(program), timeout).await
}

/// The next version of a stored demo program when it is `sample` with an
/// older release's actions (same product and goal); `None` keeps `stored`
/// (the same actions, or a program users have changed).
pub fn refreshed_sample(stored: &ShelfProgram, sample: &ShelfProgram) -> Option<ShelfProgram> {
    let stale = stored.product == sample.product && stored.goal == sample.goal && stored.actions != sample.actions;
    stale.then(|| ShelfProgram {
        version: stored.version + 1,
        provenance: Provenance { parent_version: Some(stored.version), ..sample.provenance.clone() },
        ..sample.clone()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A demo-data folder kept from an older release held demo programs
    /// whose poses no longer planned: every demo job failed.
    #[test]
    fn a_demo_program_with_an_older_releases_actions_gets_a_new_version() {
        let sample = sample_programs().remove(0);
        let mut stored = sample.clone();
        stored.version = 3;
        assert_eq!(refreshed_sample(&stored, &sample), None, "today's actions are kept");
        stored.actions.truncate(1);
        stored.actions[0].steps.pop();
        let refreshed = refreshed_sample(&stored, &sample).expect("older actions are replaced");
        assert_eq!((refreshed.version, refreshed.provenance.parent_version), (4, Some(3)));
        assert_eq!(refreshed.actions, sample.actions);
        refreshed.validate().expect("a valid program");
        let mut taught = stored.clone();
        taught.goal.columns = 5;
        assert_eq!(refreshed_sample(&taught, &sample), None, "a program users changed is theirs");
    }
}
