//! Shelf records kept in step with the jobs.
use super::tests::*;
use super::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::{AuditFindings, JobEvent, SlotIndex};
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
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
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
    put_layouts(store.as_ref());
    store.put_program(&samples()[1]).unwrap();
    let mut fleet = Fleet::load(store.clone(), rules(), Arc::default(), T0).unwrap();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    let before = fleet.shelf(&shelf_a()).unwrap().clone();
    let again = Fleet::load(store.clone(), rules(), Arc::default(), T0 + 10).unwrap();
    assert_eq!(again.shelf(&shelf_a()), Some(&before));
    // A store from before shelves were kept: the records come from its jobs.
    let old: Arc<dyn skill_store::Storage> = Arc::new(skill_store::MemoryStorage::new());
    put_layouts(old.as_ref());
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
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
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
    // Cancelled before anything was seen: the shelf is as it was, the
    // boxes on it.
    fleet.handle_request(Request::CancelJob(cans), T0 + 6);
    let shelf = fleet.shelf(&shelf_a()).unwrap();
    assert_eq!((shelf.product.as_str(), shelf.filled.len(), shelf.active_job.as_ref()), ("cereal box", 3, None));
}

#[test]
fn an_audit_that_finds_a_shelf_low_queues_one_restock() {
    let mut fleet = fleet_with_program();
    let fill = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &fill, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
    // Scan the store: one audit for the one known shelf; it claims nothing.
    let Reply::Queued(audits) = fleet.handle_request(Request::Scan(ShelfQuery { store: Some(sid("store-a")), limit: 10, ..Default::default() }), T0 + 2).0
    else {
        panic!()
    };
    assert_eq!(audits.len(), 1);
    assert_eq!(fleet.job(&audits[0]).unwrap().job.quantity, Quantity::Audit);
    assert_eq!(fleet.shelf(&shelf_a()).unwrap().active_job, None);
    // The robot's idle state after the fill job, then the audit.
    fleet.on_state(&sid("store-a"), &rid("fetch-1"), idle("fetch-1", "store-a", 2), T0 + 2);
    assert_eq!(assigned(&fleet.dispatch(T0 + 3)), [("fetch-1".into(), audits[0].to_string(), 1)]);
    // Shoppers took two of the three boxes: 33% < 70%.
    let empty = vec![SlotIndex { row: 0, column: 0, stack: 0 }, SlotIndex { row: 0, column: 2, stack: 0 }];
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &audits[0], 1, JobEvent::Audited { empty }), T0 + 4);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &audits[0], 1, JobEvent::Completed { placed: 0 }), T0 + 5);
    let shelf = fleet.shelf(&shelf_a()).unwrap().clone();
    assert_eq!(shelf.filled, [SlotIndex { row: 0, column: 1, stack: 0 }]);
    assert_eq!(shelf.seen_by, Some(SeenBy::Audit { job: audits[0].clone(), robot: rid("fetch-1") }));
    let restock = shelf.active_job.clone().expect("the audit queued a restocking job");
    let record = fleet.job(&restock).unwrap().clone();
    assert_eq!((record.job.quantity, record.state.clone()), (Quantity::Fill, JobState::Queued));
    assert!(record.waiting.as_deref().unwrap().starts_with(&format!("queued by audit {}", audits[0])), "{:?}", record.waiting);
    let cause = protocol::JobCause::Audit { audit: audits[0].clone(), robot: rid("fetch-1"), seen_ms: T0 + 4, filled: 1, slots: 3, threshold_pct: 70 };
    assert_eq!(record.cause, Some(cause), "the job keeps the audit that caused it");
    // It survives the dispatcher's waiting notes and a restart.
    fleet.dispatch(T0 + 5);
    assert_eq!(fleet.job(&restock).unwrap().cause, record.cause);
    let restarted = Fleet::load(fleet.storage.clone(), rules(), Arc::default(), T0 + 5).unwrap();
    assert_eq!(restarted.job(&restock).unwrap().cause, record.cause);
    assert_eq!(Metrics::get(&fleet.metrics().jobs_from_audits), 1);
    // A second audit while that job is open queues nothing more.
    let Reply::Queued(again) = fleet.handle_request(Request::Scan(ShelfQuery { limit: 10, ..Default::default() }), T0 + 6).0 else { panic!() };
    bring_online(&mut fleet, "fetch-2", "store-a");
    let out = assigned(&fleet.dispatch(T0 + 7));
    let holder = out.iter().find(|(_, j, _)| *j == again[0].to_string()).map(|(r, _, _)| r.clone()).expect("the second audit runs");
    let empty = vec![SlotIndex { row: 0, column: 0, stack: 0 }];
    fleet.on_report(&rid(&holder), report(&holder, &again[0], 1, JobEvent::Audited { empty }), T0 + 8);
    let open: Vec<_> = fleet.jobs().filter(|r| r.job.quantity == Quantity::Fill && !r.state.is_terminal()).collect();
    assert_eq!(open.len(), 1, "at most one open restocking job per shelf");
    // A store without known shelves has nothing to scan, and says so.
    let reply = fleet.handle_request(Request::Scan(ShelfQuery { store: Some(sid("store-b")), limit: 10, ..Default::default() }), T0 + 9).0;
    assert!(matches!(reply, Reply::Error { kind: ErrorKind::NotFound, .. }), "{reply:?}");
}

/// A shelf filled by fetch-1, scanned, and the audit assigned to fetch-1
/// (at T0 + 3): the fleet and the audit jobs.
fn audit_assigned_after_a_fill() -> (Fleet, Vec<JobId>) {
    let mut fleet = fleet_with_program();
    let fill = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &fill, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
    let Reply::Queued(audits) = fleet.handle_request(Request::Scan(ShelfQuery { limit: 10, ..Default::default() }), T0 + 2).0 else { panic!() };
    fleet.on_state(&sid("store-a"), &rid("fetch-1"), idle("fetch-1", "store-a", 2), T0 + 2);
    fleet.dispatch(T0 + 3);
    (fleet, audits)
}

#[test]
fn an_audit_of_a_shelf_above_the_threshold_queues_nothing() {
    let (mut fleet, audits) = audit_assigned_after_a_fill();
    // Nothing taken: 100% is above 70%, nothing is queued.
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &audits[0], 1, JobEvent::Audited { empty: vec![] }), T0 + 4);
    assert_eq!(fleet.shelf(&shelf_a()).unwrap().fill_ratio, 1.0);
    assert_eq!(fleet.jobs().filter(|r| !r.state.is_terminal() && r.job.quantity == Quantity::Fill).count(), 0);
}

/// What an audit could not see is not counted filled, and what it found
/// out of place is kept on the shelf record.
#[test]
fn an_audit_keeps_hidden_slots_items_off_their_slot_and_foreign_objects() {
    let (mut fleet, audits) = audit_assigned_after_a_fill();
    let slot = |column| SlotIndex { row: 0, column, stack: 0 };
    let findings = AuditFindings { empty: vec![], hidden: vec![slot(0)], off_slot: vec![slot(2)], foreign: 2, label_turned: vec![slot(1)] };
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &audits[0], 1, JobEvent::Inspected(findings)), T0 + 4);
    let shelf = fleet.shelf(&shelf_a()).unwrap();
    assert_eq!(shelf.filled, [slot(1), slot(2)], "a hidden slot is not known filled; one off its slot still holds its item");
    assert_eq!((shelf.hidden.clone(), shelf.off_slot.clone(), shelf.foreign), (vec![slot(0)], vec![slot(2)], 2));
    // 2 of 3 is below 70%: the shelf gets a restocking job.
    assert!(shelf.active_job.is_some());
}

/// A full shelf whose audit found a label turned away needs a look, and
/// says why; it is no reason to restock.
#[test]
fn an_audit_that_finds_a_label_turned_asks_for_a_check() {
    let (mut fleet, audits) = audit_assigned_after_a_fill();
    let slot = |column| SlotIndex { row: 0, column, stack: 0 };
    let findings = AuditFindings { label_turned: vec![slot(1)], ..AuditFindings::default() };
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &audits[0], 1, JobEvent::Inspected(findings)), T0 + 4);
    let shelf = fleet.shelf(&shelf_a()).unwrap().clone();
    assert_eq!((shelf.label_turned.clone(), shelf.fill_ratio, shelf.active_job.clone()), (vec![slot(1)], 1.0, None));
    let attention = fleet.attention(&shelf);
    assert_eq!(attention.urgency, Urgency::Check);
    assert!(attention.reason.contains("1 item(s) with the label turned away"), "{}", attention.reason);
}

#[test]
fn a_store_with_an_audit_schedule_is_scanned_every_period() {
    let mut schedule = std::collections::BTreeMap::new();
    schedule.insert("store-a".to_string(), 1);
    let mut fleet = fleet_with_rules(FleetRules { audit_every_min_by_store: schedule, ..rules() });
    let fill = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &fill, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
    let audits = |fleet: &Fleet| fleet.jobs().filter(|r| r.job.quantity == Quantity::Audit).count();
    fleet.tick(T0 + 59_999);
    assert_eq!(audits(&fleet), 0, "not before a minute has passed since the start");
    fleet.tick(T0 + 60_000);
    assert_eq!(audits(&fleet), 1, "one audit per known shelf of the store");
    fleet.tick(T0 + 61_000);
    assert_eq!(audits(&fleet), 1);
    fleet.tick(T0 + 120_000);
    assert_eq!(audits(&fleet), 2);
}
