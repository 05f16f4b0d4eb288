//! Shelf records kept in step with the jobs.
use super::tests::*;
use super::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::{JobEvent, SlotIndex};
use protocol::*;

fn shelf_a() -> ShelfId {
    ShelfId { store: sid("store-a"), aisle: 1, bay: 1, board: 1 }
}

fn shelves(fleet: &mut Fleet, query: ShelfQuery) -> ShelfPage {
    match fleet.handle_request(Request::ListShelves(query), T0).0 {
        Reply::Shelves(page) => page,
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_job_makes_its_shelf_and_its_reports_fill_it() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    let shelf = fleet.shelf(&shelf_a()).expect("a submitted job makes its shelf").clone();
    assert_eq!((shelf.slots, shelf.filled.len(), shelf.active_job.as_ref()), (3, 0, Some(&job)));
    assert_eq!(shelf.product, "cereal box");
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    let placed = |column, n| JobEvent::Placed { slot: SlotIndex { row: 0, column, stack: 0 }, placed: n, total: 3 };
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Started { total: 3 }), T0 + 1);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, placed(2, 1)), T0 + 2);
    let shelf = fleet.shelf(&shelf_a()).unwrap();
    assert_eq!(shelf.filled, [SlotIndex { row: 0, column: 2, stack: 0 }]);
    assert!((shelf.fill_ratio - 1.0 / 3.0).abs() < 1e-6);
    assert_eq!(shelf.seen_by, Some(SeenBy::Job { job: job.clone(), robot: rid("fetch-1") }));
    // The shelf is on the live feed.
    assert!(fleet.take_changes().shelves.iter().any(|s| s.id == shelf_a()));
    // A completed fill job filled every slot and frees the shelf.
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    let shelf = fleet.shelf(&shelf_a()).unwrap();
    assert_eq!((shelf.filled.len(), shelf.fill_ratio, shelf.active_job.clone()), (3, 1.0, None));
}

#[test]
fn listing_filters_by_location_and_fill_and_pages() {
    let mut fleet = fleet_with_program();
    for aisle in 1..=5u16 {
        let spec = JobSpec {
            store: sid("store-a"),
            shelf: ShelfLocation { aisle, bay: 1, board: 1, geometry: ShelfGeometry::default() },
            program: ProgramId::new("cereal-boxes").unwrap(),
            program_version: None,
            quantity: Quantity::Fill,
            priority: 1,
            not_before_ms: None,
            deadline_ms: None,
        };
        assert!(matches!(fleet.handle_request(Request::SubmitJob(spec), T0).0, Reply::JobAccepted(_)));
    }
    let all = shelves(&mut fleet, ShelfQuery { limit: 2, offset: 1, ..Default::default() });
    assert_eq!(all.total, 5);
    assert_eq!(all.shelves.iter().map(|s| s.id.aisle).collect::<Vec<_>>(), [2, 3]);
    let aisle_4 = shelves(&mut fleet, ShelfQuery { aisle: Some(4), limit: 10, ..Default::default() });
    assert_eq!((aisle_4.total, aisle_4.shelves[0].id.aisle), (1, 4));
    assert_eq!(shelves(&mut fleet, ShelfQuery { below: Some(0.7), limit: 10, ..Default::default() }).total, 5);
    assert_eq!(shelves(&mut fleet, ShelfQuery { store: Some(sid("store-b")), limit: 10, ..Default::default() }).total, 0);
    let missing = ShelfId { aisle: 9, ..shelf_a() };
    assert!(matches!(fleet.handle_request(Request::GetShelf(missing), T0).0, Reply::Error { kind: ErrorKind::NotFound, .. }));
}

#[test]
fn shelves_survive_a_restart_and_are_rebuilt_for_an_old_store() {
    let store: Arc<dyn skill_store::Storage> = Arc::new(skill_store::MemoryStorage::new());
    store.put_program(&samples()[1]).unwrap();
    let mut fleet = Fleet::load(store.clone(), rules(), Arc::default(), T0).unwrap();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    let before = fleet.shelf(&shelf_a()).unwrap().clone();
    let again = Fleet::load(store.clone(), rules(), Arc::default(), T0 + 10).unwrap();
    assert_eq!(again.shelf(&shelf_a()), Some(&before));
    // A store from before shelves were kept: the records come from its jobs.
    let old: Arc<dyn skill_store::Storage> = Arc::new(skill_store::MemoryStorage::new());
    old.put_program(&samples()[1]).unwrap();
    for record in store.jobs().unwrap() {
        old.put_job(&record).unwrap();
    }
    let rebuilt = Fleet::load(old.clone(), rules(), Arc::default(), T0 + 10).unwrap();
    let shelf = rebuilt.shelf(&shelf_a()).expect("rebuilt from the jobs");
    assert_eq!((shelf.filled.len(), shelf.active_job.clone()), (3, None));
    assert_eq!(old.shelves().unwrap().len(), 1, "and written back");
}

#[test]
fn another_program_on_a_shelf_starts_it_empty() {
    let mut fleet = fleet_with_program();
    fleet.handle_request(Request::UploadProgram(samples()[0].clone()), T0);
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    assert_eq!(fleet.shelf(&shelf_a()).unwrap().filled.len(), 3);
    let spec = JobSpec {
        store: sid("store-a"),
        shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: ProgramId::new("tin-cans").unwrap(),
        program_version: None,
        quantity: Quantity::Items(2),
        priority: 1,
        not_before_ms: None,
        deadline_ms: None,
    };
    let Reply::JobAccepted(cans) = fleet.handle_request(Request::SubmitJob(spec), T0 + 5).0 else { panic!() };
    let shelf = fleet.shelf(&shelf_a()).unwrap();
    assert_eq!((shelf.product.as_str(), shelf.filled.len(), shelf.active_job.as_ref()), ("tin can", 0, Some(&cans)));
    assert!(shelf.slots > 3);
    // Cancelling the open job frees the shelf.
    fleet.handle_request(Request::CancelJob(cans), T0 + 6);
    assert_eq!(fleet.shelf(&shelf_a()).unwrap().active_job, None);
}
