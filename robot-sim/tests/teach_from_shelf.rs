//! The robot's teaching host fed by the simulated camera: "perceive the
//! shelf" on the dashboard, end to end below the HTTP API.

use std::time::Instant;

use protocol::messages::coordinator_to_robot::TeachRequest;
use protocol::messages::robot_to_coordinator::{TeachErrorKind, TeachReply};
use protocol::teach::Stocking;
use protocol::ShelfGeometry;
use robot_agent::teaching::TeachingHost;

/// The session's view after a step; anything else fails the test.
fn view_of(reply: TeachReply) -> protocol::teach::TeachView {
    let TeachReply::View(view) = reply else { panic!("expected a view, got {reply:?}") };
    view
}

/// "Perceive the shelf": a robot in front of a stocked shelf teaches
/// the session every product its camera sees, as drag and drop would,
/// and the suggestions follow.
#[test]
fn a_robot_teaches_from_the_shelf_in_front_of_it() {
    use protocol::{Arrangement, Rows, ShelfLocation, StoreId};
    use robot_agent::executor::JobExecutor;
    use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
    use robot_sim::scene::{slots_scene, teaching_corner};
    use robot_sim::SimulatedFetch;
    let product = protocol::product::table_ii_products().into_iter().find(|p| p.name == "soda can").unwrap();
    let shelf = ShelfGeometry::default();
    let goal = Arrangement { rows: Rows::FillDepth, columns: 3, stacks: 2, ..Arrangement::default() };
    let slots = goal.slots(&product, &shelf).unwrap();
    let corner = teaching_corner(&slots, 7);
    let site = robot_agent::devices::Site { store: StoreId::new("s").unwrap(), shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: shelf } };
    let body = SimulatedFetch::at(slots_scene(&product, &shelf, &corner, 3), site, product.clone());
    let mut robot = FetchExecutor::new(body, FetchConfig::default());
    let seen = robot.perceive_shelf(&product).unwrap();
    // Some stand behind stacks, out of the camera's view; each seen is
    // one of the cans, within a third of its footprint.
    assert!((5..=corner.len()).contains(&seen.len()), "{seen:?}");
    for s in &seen {
        assert!(corner.iter().any(|c| c.stack == s.stack && (c.x - s.x).hypot(c.y - s.y) < product.width_m / 3.0), "{s:?} is not one of the cans");
    }
    let mut host = TeachingHost::default();
    view_of(host.handle(TeachRequest::Start { session: 4, product: product.clone(), shelf }, None, Instant::now()));
    let taught = view_of(host.demonstrate_seen(4, &seen, Stocking::Partial, Instant::now()));
    assert_eq!(taught.placements.len(), seen.len());
    assert_eq!(taught.suggestions.first().map(|s| s.arrangement), Some(goal), "{:?}", taught.suggestions);
    // Nothing of the product in view is a clear refusal, not an empty lesson.
    let empty = robot_agent::devices::Site { store: StoreId::new("s").unwrap(), shelf: ShelfLocation { aisle: 2, bay: 1, board: 1, geometry: shelf } };
    let mut bare = FetchExecutor::new(SimulatedFetch::at(slots_scene(&product, &shelf, &[], 3), empty, product.clone()), FetchConfig::default());
    let nothing = bare.perceive_shelf(&product).unwrap();
    assert!(matches!(host.demonstrate_seen(4, &nothing, Stocking::Full, Instant::now()), TeachReply::Error { kind: TeachErrorKind::Refused, .. }));
}

/// "Perceive the shelf" on a full shelf, said full: its counts become the
/// session's specifications, so the goal comes first with no guess about
/// how far it extends; said partial, the same shelf only demonstrates.
#[test]
fn a_full_shelf_said_full_specifies_its_counts() {
    use protocol::{Arrangement, Rows, ShelfLocation, StoreId};
    use robot_agent::executor::JobExecutor;
    use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
    use robot_sim::scene::slots_scene;
    use robot_sim::SimulatedFetch;
    let product = protocol::product::table_ii_products().into_iter().find(|p| p.name == "soda can").unwrap();
    let shelf = ShelfGeometry::default();
    let goal = Arrangement { rows: Rows::Count(1), columns: 3, stacks: 2, ..Arrangement::default() };
    let slots = goal.slots(&product, &shelf).unwrap();
    let site = robot_agent::devices::Site { store: StoreId::new("s").unwrap(), shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: shelf } };
    let mut robot = FetchExecutor::new(SimulatedFetch::at(slots_scene(&product, &shelf, &slots, 3), site, product.clone()), FetchConfig::default());
    let seen = robot.perceive_shelf(&product).unwrap();
    assert_eq!(seen.len(), slots.len(), "{seen:?}");
    let mut host = TeachingHost::default();
    for (session, stocking) in [(1, Stocking::Full), (2, Stocking::Partial)] {
        view_of(host.handle(TeachRequest::Start { session, product: product.clone(), shelf }, None, Instant::now()));
        let view = view_of(host.demonstrate_seen(session, &seen, stocking, Instant::now()));
        assert_eq!(view.placements.len(), seen.len());
        let specified = view.constraints.columns.is_some();
        match stocking {
            Stocking::Full => {
                assert!(specified && view.constraints.stacks.is_some(), "{:?}", view.constraints);
                assert_eq!(view.suggestions.first().map(|s| s.arrangement), Some(goal), "{:?}", view.suggestions);
            }
            Stocking::Partial => assert!(!specified, "a partial shelf specifies nothing: {:?}", view.constraints),
        }
    }
}
