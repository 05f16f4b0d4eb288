//! Battery and aisle rules of dispatch.
use super::tests::*;
use super::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::JobEvent;
use protocol::*;

fn submit_at(fleet: &mut Fleet, aisle: u16, bay: u16, quantity: Quantity) -> JobId {
    submit_program(fleet, "cereal-boxes", aisle, bay, quantity)
}

/// A store of deep boards (0.6 × 0.9 m) and a program of tin cans
/// filling them three high: 252 slots a board, for jobs of many items.
fn fleet_for_long_jobs() -> Fleet {
    let mut fleet = fleet_with_program();
    let deep = ShelfGeometry { width_m: 0.6, depth_m: 0.9, clearance_m: 0.35 };
    fleet.handle_request(Request::PutLayout(StoreLayout::uniform(sid("store-a"), 20, 10, 3, deep)), T0);
    let cans = ShelfProgram {
        id: ProgramId::new("bulk-cans").unwrap(),
        goal: Arrangement { rows: Rows::FillDepth, columns: 7, stacks: 3, ..Arrangement::default() },
        ..samples()[0].clone()
    };
    let stored = fleet.handle_request(Request::UploadProgram(cans), T0).0;
    assert!(matches!(stored, Reply::ProgramStored(_)), "{stored:?}");
    fleet
}

fn submit_program(fleet: &mut Fleet, program: &str, aisle: u16, bay: u16, quantity: Quantity) -> JobId {
    let spec = JobSpec {
        store: sid("store-a"),
        shelf: ShelfLocation { aisle, bay, board: 1, geometry: ShelfGeometry::default() },
        program: ProgramId::new(program).unwrap(),
        program_version: None,
        quantity,
        priority: 1,
        not_before_ms: None,
        deadline_ms: None,
    };
    match fleet.handle_request(Request::SubmitJob(spec), T0).0 {
        Reply::JobAccepted(id) => id,
        other => panic!("{other:?}"),
    }
}

fn report_state(fleet: &mut Fleet, robot: &str, seq: u64, status: RobotStatus, battery: f32, now: TimestampMs) -> Vec<Outbound> {
    let state = RobotState { status, battery, ..idle(robot, "store-a", seq) };
    fleet.on_state(&sid("store-a"), &rid(robot), state, now)
}

fn charge_orders(out: &[Outbound]) -> Vec<String> {
    out.iter().filter(|o| o.command == Command::Charge).map(|o| o.robot.to_string()).collect()
}

#[test]
fn a_low_robot_is_sent_to_charge_and_gets_work_once_charged() {
    let mut fleet = fleet_with_program();
    let job = submit_at(&mut fleet, 1, 1, Quantity::Fill);
    bring_online(&mut fleet, "fetch-1", "store-a");
    report_state(&mut fleet, "fetch-1", 2, RobotStatus::Idle, 0.2, T0);
    let out = fleet.dispatch(T0 + 1);
    assert_eq!(charge_orders(&out), ["fetch-1"]);
    assert!(assigned(&out).is_empty(), "a robot below charge_below takes no job");
    let waiting = fleet.job(&job).unwrap().waiting.clone().unwrap();
    assert!(waiting.contains("charging"), "{waiting}");
    // Not told again every pass.
    assert!(charge_orders(&fleet.dispatch(T0 + 2)).is_empty());
    // It charges on the dock, then reports idle and full.
    report_state(&mut fleet, "fetch-1", 3, RobotStatus::Charging, 0.6, T0 + 3);
    assert!(fleet.dispatch(T0 + 4).is_empty());
    report_state(&mut fleet, "fetch-1", 4, RobotStatus::Idle, 0.98, T0 + 5);
    assert_eq!(assigned(&fleet.dispatch(T0 + 6)), [("fetch-1".into(), job.to_string(), 1)]);
}

#[test]
fn a_robot_whose_charge_cannot_cover_the_job_and_the_reserve_tops_up_for_it() {
    let mut fleet = fleet_for_long_jobs();
    // 40 items: 16% of a charge, plus 3 m back to the dock.
    let job = submit_program(&mut fleet, "bulk-cans", 1, 1, Quantity::Items(40));
    bring_online(&mut fleet, "fetch-1", "store-a");
    // A smaller job that fits its charge goes first.
    let small = submit_at(&mut fleet, 2, 1, Quantity::Items(3));
    report_state(&mut fleet, "fetch-1", 2, RobotStatus::Idle, 0.30, T0);
    let out = fleet.dispatch(T0 + 1);
    assert_eq!(assigned(&out), [("fetch-1".into(), small.to_string(), 1)]);
    assert!(charge_orders(&out).is_empty(), "a robot given work is not sent to charge");
    let waiting = fleet.job(&job).unwrap().waiting.clone().unwrap();
    assert!(waiting.starts_with("no idle robot has the charge for it: it needs 16% plus the 15% reserve; the best, fetch-1, has 30%"), "{waiting}");
    // Back from the small job, still short: it goes to charge for the big
    // one rather than waiting beside it (above charge_below, it would
    // never be sent otherwise), once, and takes it when charged.
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &small, 1, JobEvent::Completed { placed: 3 }), T0 + 2);
    report_state(&mut fleet, "fetch-1", 3, RobotStatus::Idle, 0.29, T0 + 3);
    let out = fleet.dispatch(T0 + 4);
    assert!(assigned(&out).is_empty());
    assert_eq!(charge_orders(&out), ["fetch-1"]);
    assert!(fleet.job(&job).unwrap().waiting.clone().unwrap().contains("fetch-1 goes to charge for it"));
    report_state(&mut fleet, "fetch-1", 4, RobotStatus::Idle, 0.29, T0 + 5);
    assert!(fleet.dispatch(T0 + 6).is_empty(), "the order stands until the robot charges: no job, no second order");
    report_state(&mut fleet, "fetch-1", 5, RobotStatus::Charging, 0.5, T0 + 7);
    assert!(fleet.dispatch(T0 + 8).is_empty());
    report_state(&mut fleet, "fetch-1", 6, RobotStatus::Idle, 0.98, T0 + 9);
    assert_eq!(assigned(&fleet.dispatch(T0 + 10)), [("fetch-1".into(), job.to_string(), 1)]);
}

#[test]
fn a_job_beyond_one_full_charge_waits_and_says_so() {
    let mut fleet = fleet_for_long_jobs();
    // 250 items: a whole charge before the reserve.
    let job = submit_program(&mut fleet, "bulk-cans", 1, 1, Quantity::Items(250));
    bring_online(&mut fleet, "fetch-1", "store-a");
    report_state(&mut fleet, "fetch-1", 2, RobotStatus::Idle, 0.9, T0);
    let out = fleet.dispatch(T0 + 1);
    assert!(assigned(&out).is_empty() && charge_orders(&out).is_empty(), "no charging for a job no charge covers");
    let waiting = fleet.job(&job).unwrap().waiting.clone().unwrap();
    assert!(waiting.contains("more than a full charge"), "{waiting}");
}

#[test]
fn a_fill_of_a_shelf_never_seen_costs_the_goals_slots() {
    let mut fleet = fleet_with_program();
    // The cereal boxes' goal: three boxes in a row, on a shelf with no
    // record yet; a robot at 30% covers it.
    let job = submit_at(&mut fleet, 1, 1, Quantity::Fill);
    bring_online(&mut fleet, "fetch-1", "store-a");
    report_state(&mut fleet, "fetch-1", 2, RobotStatus::Idle, 0.30, T0);
    assert_eq!(assigned(&fleet.dispatch(T0 + 1)), [("fetch-1".into(), job.to_string(), 1)]);
}

#[test]
fn two_jobs_in_one_aisle_run_one_after_the_other() {
    let mut fleet = fleet_with_rules(FleetRules { robots_per_aisle: 1, ..rules() });
    let first = submit_at(&mut fleet, 4, 1, Quantity::Fill);
    let second = submit_at(&mut fleet, 4, 2, Quantity::Fill);
    let elsewhere = submit_at(&mut fleet, 5, 1, Quantity::Fill);
    for robot in ["fetch-1", "fetch-2", "fetch-3"] {
        bring_online(&mut fleet, robot, "store-a");
    }
    let out = assigned(&fleet.dispatch(T0 + 1));
    let jobs: Vec<&str> = out.iter().map(|(_, j, _)| j.as_str()).collect();
    assert_eq!(jobs, [first.as_str(), elsewhere.as_str()], "one robot per aisle; another aisle is not held up");
    let waiting = fleet.job(&second).unwrap().waiting.clone().unwrap();
    assert!(waiting.starts_with("aisle 4 busy"), "{waiting}");
    assert!(assigned(&fleet.dispatch(T0 + 2)).is_empty());
    // The first ends: the second goes.
    let holder = out.iter().find(|(_, j, _)| j == first.as_str()).unwrap().0.clone();
    deliver(&mut fleet, &rid(&holder), report(&holder, &first, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    let next = assigned(&fleet.dispatch(T0 + 4));
    assert_eq!(next.len(), 1);
    assert_eq!(next[0].1, second.to_string());
}

/// A completion claiming more items than the robot reported placing is
/// refused and counted: the job keeps its count and its shelf is not
/// recorded full (the probe's `Completed { placed: 30 }` after 3 of 30).
#[test]
fn a_completion_claiming_more_than_was_placed_is_refused() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Started { total: 3 }), T0 + 1);
    let placed = JobEvent::Placed { slot: protocol::messages::robot_to_coordinator::SlotIndex { row: 0, column: 0, stack: 0 }, placed: 1, total: 3 };
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, placed), T0 + 2);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    let record = fleet.job(&job).unwrap();
    assert!(matches!(record.state, JobState::Running { .. }), "{:?}", record.state);
    assert_eq!(record.progress.placed, 1);
    let shelf = fleet.shelf(&ShelfId { store: sid("store-a"), aisle: 1, bay: 1, board: 1 }).unwrap();
    assert_eq!(shelf.filled.len(), 1, "the shelf keeps what was reported");
    assert!(fleet.metrics().refusals_by_reason().iter().any(|(r, n)| *r == "a completion claiming more than was placed" && *n == 1));
    // The honest completion is taken.
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 1 }), T0 + 4);
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Completed { .. }));
}

/// A state whose sequence number leaps (the probe's 2^63) or whose clock
/// runs far ahead is refused and counted; the robot's next honest state is
/// taken as before.
#[test]
fn sequence_jumps_and_clocks_far_ahead_are_refused() {
    let mut fleet = fleet_with_program();
    bring_online(&mut fleet, "fetch-1", "store-a");
    let leap = RobotState { status: RobotStatus::Fault, battery: 0.02, ..idle("fetch-1", "store-a", 1 << 63) };
    fleet.on_state(&sid("store-a"), &rid("fetch-1"), leap, T0 + 1);
    let ahead = RobotState { status: RobotStatus::Fault, at_ms: T0 + 3_600_000, ..idle("fetch-1", "store-a", 2) };
    fleet.on_state(&sid("store-a"), &rid("fetch-1"), ahead, T0 + 2);
    let state = fleet.robot_states().into_iter().find(|s| s.robot == rid("fetch-1")).unwrap();
    assert_eq!((state.status, state.seq), (RobotStatus::Idle, 1), "neither was taken");
    let reasons = fleet.metrics().refusals_by_reason();
    for reason in ["a state whose sequence number jumps ahead", "a state from a clock too far ahead"] {
        assert!(reasons.iter().any(|(r, n)| *r == reason && *n == 1), "{reason}: {reasons:?}");
    }
    let honest = RobotState { battery: 0.9, ..idle("fetch-1", "store-a", 3) };
    fleet.on_state(&sid("store-a"), &rid("fetch-1"), honest, T0 + 3);
    assert_eq!(fleet.robot_states().into_iter().find(|s| s.robot == rid("fetch-1")).unwrap().seq, 3);
}

/// The library is bounded by the config: a program past
/// `library_max_programs`, or a version past `library_max_versions`, is
/// refused with the reason, by upload and by import (all or nothing).
#[test]
fn the_program_library_is_bounded() {
    let mut fleet = fleet_with_rules(FleetRules { library_max_programs: 2, library_max_versions: 2, ..rules() });
    let base = samples()[0].clone();
    let program = |id: &str, version: u32| ShelfProgram { id: ProgramId::new(id).unwrap(), version, ..base.clone() };
    let upload = |fleet: &mut Fleet, p: ShelfProgram| fleet.handle_request(Request::UploadProgram(p), T0).0;
    // cereal-boxes is there already: one more fits, a third does not.
    assert!(matches!(upload(&mut fleet, program("tins", 1)), Reply::ProgramStored(_)));
    assert!(matches!(upload(&mut fleet, program("tins", 2)), Reply::ProgramStored(_)));
    match upload(&mut fleet, program("tins", 3)) {
        Reply::Error { kind: ErrorKind::Conflict, message } => assert!(message.contains("at most 2 (library_max_versions)"), "{message}"),
        other => panic!("{other:?}"),
    }
    match upload(&mut fleet, program("soups", 1)) {
        Reply::Error { kind: ErrorKind::Conflict, message } => assert!(message.contains("holds 2 programs"), "{message}"),
        other => panic!("{other:?}"),
    }
    // An import past the bound stores nothing.
    let bundle = vec![program("soups", 1), program("beans", 1)];
    assert!(matches!(fleet.handle_request(Request::ImportPrograms(bundle), T0).0, Reply::Error { kind: ErrorKind::Conflict, .. }));
    assert!(matches!(fleet.handle_request(Request::GetProgram { id: ProgramId::new("soups").unwrap(), version: None }, T0).0, Reply::Error { .. }));
    // A bundle past library_max_bundle_bytes stores nothing, with the reason.
    let one = serde_json::to_vec(&program("soups", 1)).unwrap().len();
    let mut fleet = fleet_with_rules(FleetRules { library_max_bundle_bytes: one * 2, ..rules() });
    let bundle = vec![program("soups", 1), program("beans", 1), program("peas", 1)];
    match fleet.handle_request(Request::ImportPrograms(bundle), T0).0 {
        Reply::Error { kind: ErrorKind::BadRequest, message } => assert!(message.contains("library_max_bundle_bytes"), "{message}"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(fleet.handle_request(Request::GetProgram { id: ProgramId::new("soups").unwrap(), version: None }, T0).0, Reply::Error { .. }));
    let fits = vec![program("soups", 1), program("beans", 1)];
    assert!(matches!(fleet.handle_request(Request::ImportPrograms(fits), T0).0, Reply::Imported(_)), "two programs fit");
}

#[test]
fn a_stores_own_coordinator_refuses_other_stores_work_and_robots() {
    let mut fleet = fleet_with_rules(FleetRules { site: Some(sid("store-a")), ..rules() });
    // Its own store: served as before.
    let own = submit(&mut fleet, "store-a", 1, T0);
    assert!(fleet.job(&own).is_some());
    bring_online(&mut fleet, "fetch-1", "store-a");
    assert!(fleet.robot_states().iter().any(|r| r.robot.as_str() == "fetch-1" && r.status == RobotStatus::Idle));
    // Another store's job, layout and audit: refused, naming the site.
    let mut spec = protocol::samples::fill_spec("store-b", &samples()[1], 1);
    spec.program_version = None;
    let (reply, out) = fleet.handle_request(Request::SubmitJob(spec), T0);
    match reply {
        Reply::Error { kind: ErrorKind::BadRequest, message } => {
            assert!(message.contains("serves store store-a only") && message.contains("store-b"), "{message}")
        }
        other => panic!("{other:?}"),
    }
    assert!(out.is_empty());
    let layout = StoreLayout::uniform(sid("store-b"), 2, 2, 1, ShelfGeometry::default());
    assert!(matches!(fleet.handle_request(Request::PutLayout(layout), T0).0, Reply::Error { kind: ErrorKind::BadRequest, .. }));
    let scan = ShelfQuery { store: Some(sid("store-b")), ..ShelfQuery::default() };
    assert!(matches!(fleet.handle_request(Request::Scan(scan), T0).0, Reply::Error { kind: ErrorKind::BadRequest, .. }));
    // A robot of another store is not admitted, and counted.
    let refused = Metrics::get(&fleet.metrics().rejected_messages);
    bring_online(&mut fleet, "fetch-9", "store-b");
    assert!(fleet.robot_states().iter().all(|r| r.robot.as_str() != "fetch-9"));
    assert!(Metrics::get(&fleet.metrics().rejected_messages) > refused);
    assert_eq!(fleet.dispatch(T0 + 1).len(), 1, "the site's own job still goes to its own robot");
}

#[test]
fn each_store_at_a_glance_robots_open_jobs_and_last_contact() {
    let mut fleet = fleet_with_program();
    bring_online(&mut fleet, "fetch-1", "store-a");
    bring_online(&mut fleet, "fetch-2", "store-a");
    bring_online(&mut fleet, "fetch-3", "store-b");
    fleet.on_liveliness(sid("store-a"), rid("fetch-2"), false, T0 + 5);
    submit(&mut fleet, "store-a", 1, T0);
    submit(&mut fleet, "store-a", 1, T0);
    fleet.dispatch(T0 + 10);
    let Reply::Sites(sites) = fleet.handle_request(Request::ListSites, T0 + 20).0 else { panic!() };
    let view: Vec<(&str, u32, u32, u32)> = sites.iter().map(|s| (s.store.as_str(), s.robots, s.robots_online, s.open_jobs)).collect();
    // Both stores have layouts; store-a: one robot left, two jobs open
    // (one running on fetch-1, one queued).
    assert_eq!(view, [("store-a", 2, 1, 2), ("store-b", 1, 1, 0)]);
    assert_eq!(sites[0].last_contact_ms, Some(T0 + 5), "fetch-2 was last heard going offline");
    assert_eq!(sites[1].last_contact_ms, Some(T0));
    // A store's own coordinator shows its own store only.
    let site = fleet_with_rules(FleetRules { site: Some(sid("store-b")), ..rules() });
    assert_eq!(site.site_summaries().iter().map(|s| s.store.as_str()).collect::<Vec<_>>(), ["store-b"]);
}
