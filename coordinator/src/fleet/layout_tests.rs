//! A store manager's rules: jobs checked against the stores' layouts,
//! retries, no phantom shelves, shelves by urgency, jobs newest first.
use super::tests::*;
use super::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::JobEvent;
use protocol::*;

fn spec_at(store: &str, aisle: u16, quantity: Quantity) -> JobSpec {
    JobSpec {
        store: sid(store),
        shelf: ShelfLocation { aisle, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: ProgramId::new("cereal-boxes").unwrap(),
        program_version: None,
        quantity,
        priority: 1,
        not_before_ms: None,
        deadline_ms: None,
    }
}

fn refusal(fleet: &mut Fleet, spec: JobSpec) -> String {
    match fleet.handle_request(Request::SubmitJob(spec), T0).0 {
        Reply::Error { kind: ErrorKind::BadRequest, message } => message,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[test]
fn a_job_the_layout_cannot_hold_is_refused_naming_the_problem() {
    let mut fleet = fleet_with_program();
    let unknown = refusal(&mut fleet, spec_at("store-zzz", 1, Quantity::Fill));
    assert!(unknown.contains("no store store-zzz"), "{unknown}");
    let far = refusal(&mut fleet, spec_at("store-a", 4000, Quantity::Fill));
    assert_eq!(far, "store store-a has no aisle 4000 (its aisles: 1–20)");
    let slots = samples()[1].goal.slots(&samples()[1].product, &ShelfGeometry::default()).unwrap().len();
    let many = refusal(&mut fleet, spec_at("store-a", 1, Quantity::Items(400)));
    assert!(many.starts_with("400 items do not fit") && many.contains(&format!("{slots} slots")), "{many}");
    assert_eq!(fleet.list_shelves(&ShelfQuery { limit: 10, ..Default::default() }).total, 0, "a refused job makes no shelf");
    assert!(fleet.jobs().next().is_none());
}

#[test]
fn a_job_takes_its_board_size_from_the_layout() {
    let mut fleet = fleet_with_program();
    let deep = ShelfGeometry { width_m: 1.2, depth_m: 0.5, clearance_m: 0.4 };
    let layout = StoreLayout {
        store: sid("store-a"),
        aisles: vec![AisleLayout { aisle: 7, bays: vec![BayLayout { bay: 1, boards: vec![BoardLayout { board: 1, geometry: deep }] }] }],
    };
    assert!(matches!(fleet.handle_request(Request::PutLayout(layout), T0).0, Reply::LayoutStored(LayoutSummary { boards: 1, .. })));
    let Reply::JobAccepted(id) = fleet.handle_request(Request::SubmitJob(spec_at("store-a", 7, Quantity::Fill)), T0).0 else { panic!() };
    assert_eq!(fleet.job(&id).unwrap().job.shelf.geometry, deep);
    // The new layout replaced the old one: aisle 1 is gone.
    assert!(refusal(&mut fleet, spec_at("store-a", 1, Quantity::Fill)).contains("has no aisle 1"));
    let Reply::Layouts(list) = fleet.handle_request(Request::ListLayouts, T0).0 else { panic!() };
    assert_eq!(list.iter().map(|l| (l.store.as_str(), l.boards)).collect::<Vec<_>>(), [("store-a", 1), ("store-b", 600)]);
}

#[test]
fn a_cancelled_job_leaves_no_shelf_record_and_a_seen_shelf_stays() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    assert_eq!(fleet.list_shelves(&ShelfQuery { limit: 10, ..Default::default() }).total, 1);
    assert_eq!(fleet.handle_request(Request::CancelJob(job), T0 + 1).0, Reply::Done);
    assert_eq!(fleet.list_shelves(&ShelfQuery { limit: 10, ..Default::default() }).total, 0, "nothing was ever seen there");
    assert!(fleet.storage.shelves().unwrap().is_empty(), "and not on disk either");
    // A shelf a robot has seen keeps its record when a later job is cancelled.
    let first = submit(&mut fleet, "store-a", 1, T0 + 2);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0 + 2);
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &first, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    let second = submit(&mut fleet, "store-a", 1, T0 + 4);
    assert_eq!(fleet.handle_request(Request::CancelJob(second), T0 + 5).0, Reply::Done);
    assert_eq!(fleet.list_shelves(&ShelfQuery { limit: 10, ..Default::default() }).total, 1);
}

#[test]
fn a_failed_job_is_retried_as_a_new_job_and_a_queued_one_is_not() {
    let mut fleet = fleet_with_rules(FleetRules { max_attempts: 1, ..rules() });
    let job = submit(&mut fleet, "store-a", 4, T0);
    assert!(matches!(fleet.handle_request(Request::RetryJob(job.clone()), T0).0, Reply::Error { kind: ErrorKind::Conflict, .. }));
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Failed { reason: "gripper slipped".into(), placed: 0 }), T0 + 1);
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Failed { .. }));
    let Reply::JobAccepted(again) = fleet.handle_request(Request::RetryJob(job.clone()), T0 + 2).0 else { panic!("a failed job is retried") };
    let (old, new) = (fleet.job(&job).unwrap().job.clone(), fleet.job(&again).unwrap());
    assert_ne!(again, job);
    assert_eq!(new.state, JobState::Queued);
    assert_eq!((&new.job.shelf, &new.job.program, new.job.quantity, new.job.priority), (&old.shelf, &old.program, old.quantity, old.priority));
    let missing = JobId::new("job-999999").unwrap();
    assert!(matches!(fleet.handle_request(Request::RetryJob(missing), T0).0, Reply::Error { kind: ErrorKind::NotFound, .. }));
}

#[test]
fn a_scan_audits_only_the_layouts_shelves() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
    let scan = |fleet: &mut Fleet| fleet.handle_request(Request::Scan(ShelfQuery { store: Some(sid("store-a")), limit: 10, ..Default::default() }), T0 + 2).0;
    assert!(matches!(scan(&mut fleet), Reply::Queued(ref jobs) if jobs.len() == 1));
    // The store is rebuilt without aisle 1: its shelf is kept, not audited.
    let layout = StoreLayout::uniform(sid("store-a"), 1, 1, 1, ShelfGeometry::default());
    let moved = StoreLayout { aisles: vec![AisleLayout { aisle: 2, ..layout.aisles[0].clone() }], ..layout };
    fleet.handle_request(Request::PutLayout(moved), T0 + 2);
    assert!(matches!(scan(&mut fleet), Reply::Error { kind: ErrorKind::NotFound, .. }));
    assert_eq!(fleet.list_shelves(&ShelfQuery { limit: 10, ..Default::default() }).total, 1);
}

/// The shelves page's "needs attention" order: a shelf below its store's
/// threshold with no job first, then one being restocked, then the rest;
/// each with its reason in words.
#[test]
fn shelves_by_urgency_put_the_one_needing_a_job_first() {
    let mut fleet = fleet_with_rules(FleetRules { max_attempts: 1, ..rules() });
    bring_online(&mut fleet, "fetch-1", "store-a");
    let run = |fleet: &mut Fleet, aisle: u16, event: JobEvent, at: TimestampMs| {
        let Reply::JobAccepted(job) = fleet.handle_request(Request::SubmitJob(spec_at("store-a", aisle, Quantity::Fill)), at).0 else { panic!() };
        fleet.dispatch(at);
        deliver(fleet, &rid("fetch-1"), report("fetch-1", &job, 1, event), at + 1);
        fleet.on_state(&sid("store-a"), &rid("fetch-1"), idle("fetch-1", "store-a", at + 2), at + 2);
    };
    run(&mut fleet, 1, JobEvent::Completed { placed: 3 }, T0);
    run(&mut fleet, 2, JobEvent::Failed { reason: "gripper slipped".into(), placed: 0 }, T0 + 10);
    fleet.handle_request(Request::SubmitJob(spec_at("store-a", 3, Quantity::Fill)), T0 + 20);
    let page = fleet.list_shelves(&ShelfQuery { limit: 10, order: ShelfOrder::Urgency, ..Default::default() });
    let order: Vec<(u16, Urgency)> = page.shelves.iter().zip(&page.attention).map(|(s, a)| (s.id.aisle, a.urgency)).collect();
    assert_eq!(order, [(2, Urgency::Restock), (3, Urgency::Restocking), (1, Urgency::Ok)]);
    assert_eq!(page.attention[0].reason, "0 % full, below the store's 70 %, and no job is open");
    assert!(page.attention[1].reason.ends_with("is restocking it"), "{}", page.attention[1].reason);
    let by_location = fleet.list_shelves(&ShelfQuery { limit: 10, ..Default::default() });
    assert_eq!(by_location.shelves.iter().map(|s| s.id.aisle).collect::<Vec<_>>(), [1, 2, 3]);
    assert_eq!(by_location.attention.len(), 3);
}

/// Jobs are listed newest first: a new job is on the first page.
#[test]
fn jobs_are_listed_newest_first() {
    let mut fleet = fleet_with_program();
    let ids: Vec<JobId> = (1..=3).map(|aisle| submit_spec(&mut fleet, spec_at("store-a", aisle, Quantity::Fill))).collect();
    let page = fleet.list_jobs(&JobQuery::page(0, 2));
    assert_eq!(page.jobs.iter().map(|r| r.job.id.clone()).collect::<Vec<_>>(), [ids[2].clone(), ids[1].clone()]);
    let queued = fleet.list_jobs(&JobQuery { state: Some(JobStateKind::Queued), limit: 1, ..JobQuery::default() });
    assert_eq!(queued.jobs[0].job.id, ids[2]);
    let in_store = fleet.list_jobs(&JobQuery { store: Some(sid("store-a")), limit: 3, ..JobQuery::default() });
    assert_eq!(in_store.jobs.last().unwrap().job.id, ids[0]);
}

fn submit_spec(fleet: &mut Fleet, spec: JobSpec) -> JobId {
    match fleet.handle_request(Request::SubmitJob(spec), T0).0 {
        Reply::JobAccepted(id) => id,
        other => panic!("{other:?}"),
    }
}
