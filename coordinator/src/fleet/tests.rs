//! The fleet's rules, each on its own.
use super::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::SlotIndex;
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport};
use protocol::*;
use skill_store::MemoryStorage;

pub(super) const T0: TimestampMs = 1_000_000;

/// Two programs as the demo has them (tin cans stacked two high, rows to
/// the depth; cereal boxes in a row), with the benchmark's bare action:
/// the fleet's rules do not look into the poses.
pub(super) fn samples() -> Vec<ShelfProgram> {
    let boxes = protocol::samples::cereal_boxes_program();
    let cans = ShelfProgram {
        id: ProgramId::new("tin-cans").unwrap(),
        product: Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap(),
        goal: Arrangement { rows: Rows::FillDepth, columns: 3, stacks: 2, ..Arrangement::default() },
        ..boxes.clone()
    };
    vec![cans, boxes]
}

pub(super) fn rules() -> FleetRules {
    FleetRules {
        max_attempts: 2,
        assign_timeout_ms: 5_000,
        restart_grace_ms: 2_000,
        holder_lease_ms: 1_000,
        max_robots: 100,
        // Most tests here put every job in aisle 1; the aisle rule has its
        // own tests (rules_tests.rs).
        robots_per_aisle: 1000,
        ..FleetRules::from_config(&crate::CoordinatorConfig::default())
    }
}

pub(super) fn fleet_with_program() -> Fleet {
    fleet_with_rules(rules())
}

/// The tests' stores, store-a and store-b: 20 aisles of 10 bays of 3
/// standard boards.
pub(super) fn put_layouts(storage: &dyn Storage) {
    for store in ["store-a", "store-b"] {
        storage.put_layout(&StoreLayout::uniform(sid(store), 20, 10, 3, ShelfGeometry::default())).unwrap();
    }
}

pub(super) fn fleet_with_rules(rules: FleetRules) -> Fleet {
    let store: Arc<dyn Storage> = Arc::new(MemoryStorage::new());
    put_layouts(store.as_ref());
    store.put_program(&samples()[1]).unwrap();
    Fleet::load(store, rules, Arc::default(), T0).unwrap()
}

pub(super) fn rid(s: &str) -> RobotId {
    RobotId::new(s).unwrap()
}

pub(super) fn sid(s: &str) -> StoreId {
    StoreId::new(s).unwrap()
}

pub(super) fn idle(robot: &str, store: &str, seq: u64) -> RobotState {
    RobotState {
        robot: rid(robot),
        store: sid(store),
        status: RobotStatus::Idle,
        battery: 1.0,
        current_job: None,
        progress: Progress::default(),
        seq,
        at_ms: T0,
        aisle: 1,
        capabilities: Capabilities::fetch(),
    }
}

pub(super) fn bring_online(fleet: &mut Fleet, robot: &str, store: &str) {
    fleet.on_liveliness(sid(store), rid(robot), true, T0);
    fleet.on_state(&sid(store), &rid(robot), idle(robot, store, 1), T0);
}

pub(super) fn submit(fleet: &mut Fleet, store: &str, priority: u8, now: TimestampMs) -> JobId {
    let spec = JobSpec {
        store: sid(store),
        shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: ProgramId::new("cereal-boxes").unwrap(),
        program_version: None,
        quantity: Quantity::Fill,
        priority,
        not_before_ms: None,
        deadline_ms: None,
    };
    match fleet.handle_request(Request::SubmitJob(spec), now).0 {
        Reply::JobAccepted(id) => id,
        other => panic!("{other:?}"),
    }
}

pub(super) fn report(robot: &str, job: &JobId, attempt: u32, event: JobEvent) -> JobReport {
    JobReport { robot: rid(robot), job: job.clone(), attempt, seq: 1, event }
}

/// Delivers `report` as a robot would: a completion comes after a
/// placement report for each item it counts (the fleet refuses one that
/// claims more), so the placements not reported yet go first.
pub(super) fn deliver(fleet: &mut Fleet, key: &RobotId, report: JobReport, now: TimestampMs) {
    if let JobEvent::Completed { placed } = report.event {
        let reported = fleet.job(&report.job).map_or(0, |r| r.progress.placed.saturating_sub(r.placed_before));
        for k in reported..placed {
            let slot = protocol::messages::robot_to_coordinator::SlotIndex { row: (k / 3) as u8, column: (k % 3) as u8, stack: 0 };
            let event = JobEvent::Placed { slot, placed: k + 1, total: placed };
            fleet.on_report(key, JobReport { event, ..report.clone() }, now);
        }
    }
    fleet.on_report(key, report, now);
}

pub(super) fn assigned(out: &[Outbound]) -> Vec<(String, String, u32)> {
    out.iter()
        .filter_map(|o| match &o.command {
            Command::Assign { job, attempt, .. } => Some((o.robot.to_string(), job.id.to_string(), *attempt)),
            _ => None,
        })
        .collect()
}

#[test]
fn high_priority_job_submitted_last_is_served_first() {
    let mut fleet = fleet_with_program();
    let low = submit(&mut fleet, "store-a", 1, T0);
    let high = submit(&mut fleet, "store-a", 9, T0 + 1);
    bring_online(&mut fleet, "fetch-1", "store-a");
    let out = fleet.dispatch(T0 + 2);
    assert_eq!(assigned(&out), [("fetch-1".into(), high.to_string(), 1)]);
    assert_eq!(fleet.job(&low).unwrap().state, JobState::Queued);
}

#[test]
fn jobs_only_go_to_idle_robots_of_their_store() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-b", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    assert!(fleet.dispatch(T0).is_empty());
    assert_eq!(fleet.job(&job).unwrap().waiting.as_deref(), Some("no robot in store store-b"));
    bring_online(&mut fleet, "fetch-2", "store-b");
    assert_eq!(assigned(&fleet.dispatch(T0)), [("fetch-2".into(), job.to_string(), 1)]);
    assert_eq!(fleet.job(&job).unwrap().waiting, None);
    // The robot now holds a job: nothing more goes to it.
    let next = submit(&mut fleet, "store-b", 1, T0);
    assert!(fleet.dispatch(T0).is_empty());
    assert_eq!(fleet.job(&next).unwrap().waiting.as_deref(), Some("all 1 online robot(s) of store store-b are busy"));
    fleet.on_liveliness(sid("store-b"), rid("fetch-2"), false, T0 + 1);
    fleet.dispatch(T0 + 2);
    assert_eq!(fleet.job(&next).unwrap().waiting.as_deref(), Some("no robot of store store-b is online"));
}

#[test]
fn failed_job_is_retried_then_fails_for_good_with_its_reason() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Failed { reason: "gripper slipped".into(), placed: 0 }), T0 + 1);
    assert_eq!(fleet.job(&job).unwrap().state, JobState::Queued);
    assert_eq!(assigned(&fleet.dispatch(T0 + 2)), [("fetch-1".into(), job.to_string(), 2)]);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 2, JobEvent::Failed { reason: "slot blocked".into(), placed: 0 }), T0 + 3);
    let record = fleet.job(&job).unwrap();
    assert_eq!(record.state, JobState::Failed { reason: "slot blocked".into(), attempt: 2 });
    assert!(record.history.iter().any(|t| t.state == JobState::Failed { reason: "gripper slipped".into(), attempt: 1 }));
}

#[test]
fn reports_from_an_old_attempt_or_another_robot_are_ignored() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    bring_online(&mut fleet, "fetch-2", "store-a");
    fleet.dispatch(T0);
    let holder = fleet.job(&job).unwrap().state.robot().unwrap().to_string();
    let other = if holder == "fetch-1" { "fetch-2" } else { "fetch-1" };
    fleet.on_report(&rid(other), report(other, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
    fleet.on_report(&rid(&holder), report(&holder, &job, 7, JobEvent::Completed { placed: 3 }), T0 + 1);
    // A report whose payload names another robot than its key.
    fleet.on_report(&rid(other), report(&holder, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 1);
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { .. }));
    assert_eq!(Metrics::get(&fleet.metrics().stale_reports), 2);
    assert_eq!(Metrics::get(&fleet.metrics().rejected_messages), 1);
    // Reordered progress never goes backwards; duplicates are harmless.
    let placed = |n| JobEvent::Placed { slot: SlotIndex { row: 0, column: 0, stack: 0 }, placed: n, total: 3 };
    fleet.on_report(&rid(&holder), report(&holder, &job, 1, JobEvent::Started { total: 3 }), T0 + 2);
    fleet.on_report(&rid(&holder), report(&holder, &job, 1, placed(2)), T0 + 3);
    fleet.on_report(&rid(&holder), report(&holder, &job, 1, placed(1)), T0 + 4);
    assert_eq!(fleet.job(&job).unwrap().progress, Progress { placed: 2, total: 3 });
    deliver(&mut fleet, &rid(&holder), report(&holder, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 5);
    deliver(&mut fleet, &rid(&holder), report(&holder, &job, 1, JobEvent::Completed { placed: 3 }), T0 + 6);
    let record = fleet.job(&job).unwrap();
    assert!(matches!(record.state, JobState::Completed { .. }));
    assert_eq!(record.history.iter().filter(|t| matches!(t.state, JobState::Completed { .. })).count(), 1);
}

#[test]
fn lost_robot_has_its_job_requeued_for_another() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    fleet.on_liveliness(sid("store-a"), rid("fetch-1"), false, T0 + 10);
    assert_eq!(fleet.job(&job).unwrap().state, JobState::Queued);
    assert_eq!(fleet.robot_states()[0].status, RobotStatus::Offline);
    bring_online(&mut fleet, "fetch-2", "store-a");
    // Not before the first robot's lease has run out: it may still be
    // finishing an item on its last confirmation.
    assert!(fleet.dispatch(T0 + 20).is_empty());
    let waiting = fleet.job(&job).unwrap().waiting.clone().unwrap();
    assert!(waiting.contains("taken back from fetch-1") && waiting.contains("lease"), "{waiting}");
    assert!(fleet.dispatch(T0 + 10 + 999).is_empty());
    assert_eq!(assigned(&fleet.dispatch(T0 + 10 + 1_000)), [("fetch-2".into(), job.to_string(), 2)]);
    // The first robot's late report from attempt 1 changes nothing.
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 30);
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { attempt: 2, .. }));
}

#[test]
fn a_retried_item_job_is_assigned_only_the_remainder() {
    let mut fleet = fleet_with_program();
    let spec = JobSpec {
        store: sid("store-a"),
        shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: ProgramId::new("cereal-boxes").unwrap(),
        program_version: None,
        quantity: Quantity::Items(3),
        priority: 1,
        not_before_ms: None,
        deadline_ms: None,
    };
    let Reply::JobAccepted(job) = fleet.handle_request(Request::SubmitJob(spec), T0).0 else { panic!() };
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    let placed = |n| JobEvent::Placed { slot: SlotIndex { row: 0, column: n as u8 - 1, stack: 0 }, placed: n, total: 3 };
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Started { total: 3 }), T0 + 1);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, placed(1)), T0 + 2);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Failed { reason: "dropped an item".into(), placed: 1 }), T0 + 3);
    let out = fleet.dispatch(T0 + 4);
    let Command::Assign { job: sent, attempt, .. } = &out[0].command else { panic!("{out:?}") };
    assert_eq!((sent.quantity, *attempt), (Quantity::Items(2), 2));
    // The second attempt counts on from the first.
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 2, JobEvent::Started { total: 2 }), T0 + 5);
    assert_eq!(fleet.job(&job).unwrap().progress, Progress { placed: 1, total: 3 });
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &job, 2, JobEvent::Completed { placed: 2 }), T0 + 6);
    assert_eq!(fleet.job(&job).unwrap().progress, Progress { placed: 3, total: 3 });
}

#[test]
fn prior_learns_from_confirmed_programs() {
    let mut fleet = fleet_with_program();
    let first = fleet.take_prior_update().expect("initial prior announced");
    assert_eq!(first.programs_learned, 1);
    assert!(fleet.take_prior_update().is_none());
    let mut cans = samples()[0].clone();
    let space = HypothesisSpace::new(true);
    let i = space.classify(&cans.goal).unwrap();
    fleet.handle_request(Request::UploadProgram(cans.clone()), T0);
    let second = fleet.take_prior_update().expect("prior changed");
    assert_eq!((second.revision, second.programs_learned), (first.revision + 1, 2));
    assert!(second.probabilities[i] > first.probabilities[i]);
    // A new version of the same program does not count twice.
    cans.version = 2;
    cans.provenance.parent_version = Some(1);
    fleet.handle_request(Request::UploadProgram(cans), T0);
    assert!(fleet.take_prior_update().is_none());
}

#[test]
fn import_is_all_or_nothing() {
    let mut fleet = fleet_with_program();
    // The stored copy: sample_programs() stamps the current time.
    let Reply::Program(boxes) = fleet.handle_request(Request::GetProgram { id: ProgramId::new("cereal-boxes").unwrap(), version: Some(1) }, T0).0 else {
        panic!()
    };
    let cans = samples()[0].clone();
    let mut boxes_v2 = boxes.clone();
    boxes_v2.version = 2;
    boxes_v2.provenance.parent_version = Some(1);
    boxes_v2.goal.columns = 2;
    // Same v1 again, a new v2 and a new program: stored 2, unchanged 1.
    let (reply, _) = fleet.handle_request(Request::ImportPrograms(vec![boxes_v2.clone(), cans.clone(), boxes.clone()]), T0);
    assert_eq!(reply, Reply::Imported(protocol::messages::coordinator_to_client::ImportCounts { stored: 2, unchanged: 1 }));
    // A conflicting v1 makes the whole bundle fail: the new program in it is not stored.
    let mut other = cans.clone();
    other.id = ProgramId::new("soda").unwrap();
    let mut clash = boxes.clone();
    clash.goal.stacks = 1;
    clash.goal.columns = 1;
    let (reply, _) = fleet.handle_request(Request::ImportPrograms(vec![other.clone(), clash]), T0);
    assert!(matches!(reply, Reply::Error { kind: ErrorKind::Conflict, .. }), "{reply:?}");
    let (reply, _) = fleet.handle_request(Request::GetProgram { id: other.id.clone(), version: None }, T0);
    assert!(matches!(reply, Reply::Error { kind: ErrorKind::NotFound, .. }));
    // A gap in versions is refused too.
    let mut v4 = boxes.clone();
    v4.version = 4;
    v4.provenance.parent_version = Some(2);
    let (reply, _) = fleet.handle_request(Request::ImportPrograms(vec![v4]), T0);
    assert!(matches!(reply, Reply::Error { kind: ErrorKind::Conflict, .. }), "{reply:?}");
}

#[test]
fn jobs_go_to_the_nearest_capable_robot_or_say_why_not() {
    let mut fleet = fleet_with_program();
    let mut state = |robot: &str, aisle: u16, grasp: f32| {
        let mut s = idle(robot, "store-a", 1);
        s.aisle = aisle;
        s.capabilities.max_grasp_m = grasp;
        fleet.on_liveliness(sid("store-a"), rid(robot), true, T0);
        fleet.on_state(&sid("store-a"), &rid(robot), s, T0);
    };
    // Cereal boxes are 70 mm at their narrow side.
    state("fetch-1", 9, 0.10);
    state("fetch-2", 2, 0.10);
    state("fetch-3", 3, 0.05);
    let job = submit(&mut fleet, "store-a", 1, T0); // shelf in aisle 1
    let out = fleet.dispatch(T0);
    assert_eq!(assigned(&out), [("fetch-2".into(), job.to_string(), 1)], "nearest capable robot");
    // Only the small gripper is left idle, and fetch-1 is busy too once it takes the next.
    let second = submit(&mut fleet, "store-a", 1, T0);
    assert_eq!(assigned(&fleet.dispatch(T0)), [("fetch-1".into(), second.to_string(), 1)]);
    let third = submit(&mut fleet, "store-a", 1, T0);
    assert!(fleet.dispatch(T0).is_empty(), "fetch-3 cannot grasp a cereal box");
    assert_eq!(fleet.job(&third).unwrap().waiting.as_deref(), Some("all 3 online robot(s) of store store-a are busy"));
    // With only incapable robots online, the job says so.
    fleet.on_liveliness(sid("store-a"), rid("fetch-1"), false, T0 + 1);
    fleet.on_liveliness(sid("store-a"), rid("fetch-2"), false, T0 + 1);
    fleet.dispatch(T0 + 2);
    let waiting = fleet.job(&third).unwrap().waiting.clone().unwrap();
    assert!(waiting.starts_with("no capable robot in store store-a: cereal box (70 mm) is wider than the gripper opens (50 mm)"), "{waiting}");
}

#[test]
fn a_robot_back_from_an_outage_is_told_to_drop_its_stale_attempt() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    bring_online(&mut fleet, "fetch-2", "store-a");
    fleet.dispatch(T0);
    let first = fleet.job(&job).unwrap().state.robot().unwrap().to_string();
    let second = if first == "fetch-1" { "fetch-2" } else { "fetch-1" };
    fleet.on_liveliness(sid("store-a"), rid(&first), false, T0 + 10);
    assert_eq!(assigned(&fleet.dispatch(T0 + 10 + 1_000)), [(second.to_string(), job.to_string(), 2)]);
    // The first robot comes back, still working on attempt 1.
    fleet.on_liveliness(sid("store-a"), rid(&first), true, T0 + 30);
    let mut working = idle(&first, "store-a", 1);
    working.status = RobotStatus::Working;
    working.current_job = Some((job.clone(), 1));
    let out = fleet.on_state(&sid("store-a"), &rid(&first), working, T0 + 40);
    assert_eq!(out, [Outbound { store: sid("store-a"), robot: rid(&first), command: Command::Cancel { job: job.clone(), attempt: 1 } }]);
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { attempt: 2, .. }));
    assert!(fleet.dispatch(T0 + 50).is_empty(), "the job is not handed out twice");
}

#[test]
fn programs_are_addressed_by_shelf_location() {
    let mut fleet = fleet_with_program();
    fleet.handle_request(Request::UploadProgram(samples()[0].clone()), T0);
    let at = |fleet: &mut Fleet, aisle| match fleet.handle_request(Request::ProgramsAtShelf { store: sid("store-a"), aisle, bay: 1, board: 1 }, T0).0 {
        Reply::Programs(list) => list.into_iter().map(|p| p.id.to_string()).collect::<Vec<_>>(),
        other => panic!("{other:?}"),
    };
    assert!(at(&mut fleet, 1).is_empty());
    submit(&mut fleet, "store-a", 1, T0); // cereal boxes at aisle 1
    let spec = JobSpec {
        store: sid("store-a"),
        shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: ProgramId::new("tin-cans").unwrap(),
        program_version: None,
        quantity: Quantity::Fill,
        priority: 1,
        not_before_ms: None,
        deadline_ms: None,
    };
    fleet.handle_request(Request::SubmitJob(spec), T0 + 5);
    assert_eq!(at(&mut fleet, 1), ["tin-cans", "cereal-boxes"], "newest first");
    assert!(at(&mut fleet, 2).is_empty());
}

#[test]
fn cancel_stops_a_running_job_on_its_robot() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    let (reply, out) = fleet.handle_request(Request::CancelJob(job.clone()), T0 + 1);
    assert_eq!(reply, Reply::Done);
    assert_eq!(out[0].command, Command::Cancel { job: job.clone(), attempt: 1 });
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Cancelled { .. }));
    let (reply, _) = fleet.handle_request(Request::CancelJob(job.clone()), T0 + 2);
    assert!(matches!(reply, Reply::Error { kind: ErrorKind::Conflict, .. }));
}

#[test]
fn assignment_not_started_in_time_is_taken_back() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    fleet.tick(T0 + 4_000);
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { .. }));
    fleet.tick(T0 + 6_000);
    assert_eq!(fleet.job(&job).unwrap().state, JobState::Queued);
}

#[test]
fn after_restart_unclaimed_jobs_are_requeued_and_claimed_ones_kept() {
    let store: Arc<dyn Storage> = Arc::new(MemoryStorage::new());
    put_layouts(store.as_ref());
    store.put_program(&samples()[1]).unwrap();
    let (kept, orphan) = {
        let mut fleet = Fleet::load(store.clone(), rules(), Arc::default(), T0).unwrap();
        let a = submit(&mut fleet, "store-a", 1, T0);
        let b = submit(&mut fleet, "store-b", 1, T0);
        bring_online(&mut fleet, "fetch-1", "store-a");
        bring_online(&mut fleet, "fetch-2", "store-b");
        assert_eq!(fleet.dispatch(T0).len(), 2);
        (a, b)
    };
    // "Restart": a new fleet over the same store.
    let mut fleet = Fleet::load(store, rules(), Arc::default(), T0 + 100).unwrap();
    fleet.on_liveliness(sid("store-a"), rid("fetch-1"), true, T0 + 200);
    let mut working = idle("fetch-1", "store-a", 5);
    working.status = RobotStatus::Working;
    working.current_job = Some((kept.clone(), 1));
    assert!(fleet.on_state(&sid("store-a"), &rid("fetch-1"), working, T0 + 300).is_empty());
    fleet.tick(T0 + 2_500);
    assert!(matches!(fleet.job(&kept).unwrap().state, JobState::Assigned { attempt: 1, .. }));
    assert_eq!(fleet.job(&orphan).unwrap().state, JobState::Queued);
}

#[test]
fn the_live_feed_carries_visible_changes_only() {
    let mut fleet = fleet_with_program();
    bring_online(&mut fleet, "r1", "store-a");
    let first = fleet.take_changes();
    assert_eq!(first.robots.len(), 1);
    assert!(first.programs, "loading learned the prior from the stored program");
    // Ten periodic states with battery noise: nothing a person would see.
    for seq in 2..12 {
        let mut state = idle("r1", "store-a", seq);
        state.battery = 1.0 - 0.0005 * seq as f32;
        fleet.on_state(&sid("store-a"), &rid("r1"), state, T0);
    }
    assert!(fleet.take_changes().is_empty());
    let mut charging = idle("r1", "store-a", 12);
    charging.status = RobotStatus::Charging;
    fleet.on_state(&sid("store-a"), &rid("r1"), charging, T0);
    let changes = fleet.take_changes();
    assert_eq!(changes.robots.iter().map(|r| r.status).collect::<Vec<_>>(), [RobotStatus::Charging]);
    let job = submit(&mut fleet, "store-a", 1, T0);
    assert_eq!(fleet.take_changes().jobs.iter().map(|j| j.job.id.clone()).collect::<Vec<_>>(), [job]);
}

/// A second robot with the id of one at work in another store (the
/// probe's duplicate `fetch-2` in store-b) is refused and counted on every
/// key: its token, its state and its report; the real robot keeps its job,
/// stays online when the impostor leaves, and completes the job.
#[test]
fn a_robot_id_online_in_one_store_cannot_be_taken_from_another() {
    let mut fleet = fleet_with_program();
    let job = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-2", "store-a");
    fleet.dispatch(T0);
    assert_eq!(fleet.job(&job).unwrap().state.robot(), Some(&rid("fetch-2")));
    let rejected = Metrics::get(&fleet.metrics().rejected_messages);
    fleet.on_liveliness(sid("store-b"), rid("fetch-2"), true, T0 + 1);
    fleet.on_state(&sid("store-b"), &rid("fetch-2"), idle("fetch-2", "store-b", 5), T0 + 1);
    fleet.on_report_in(&sid("store-b"), &rid("fetch-2"), report("fetch-2", &job, 1, JobEvent::Completed { placed: 0 }), T0 + 2);
    fleet.on_liveliness(sid("store-b"), rid("fetch-2"), false, T0 + 3);
    assert_eq!(Metrics::get(&fleet.metrics().rejected_messages), rejected + 3, "token, state and report refused");
    assert!(fleet.metrics().refusals_by_reason().iter().any(|(r, n)| *r == "a robot id already online in another store" && *n == 3));
    let state = fleet.robot_states().into_iter().find(|s| s.robot == rid("fetch-2")).unwrap();
    assert_eq!((state.store.as_str(), state.status), ("store-a", RobotStatus::Idle), "the real robot is still the one known, online");
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Assigned { .. }), "the job stays with the real robot");
    deliver(&mut fleet, &rid("fetch-2"), report("fetch-2", &job, 1, JobEvent::Completed { placed: 3 }), T0 + 4);
    assert!(matches!(fleet.job(&job).unwrap().state, JobState::Completed { .. }));
}

/// On a secured link a robot speaks only for the store its credential
/// names.
#[test]
fn a_credential_speaks_only_for_its_own_store() {
    let mut fleet = fleet_with_program();
    fleet.admit_only([(rid("fetch-1"), sid("store-a"))]);
    fleet.on_liveliness(sid("store-b"), rid("fetch-1"), true, T0);
    assert!(fleet.robot_states().is_empty(), "not admitted in store-b");
    assert!(fleet.metrics().refusals_by_reason().iter().any(|(r, _)| *r == "a robot speaking for another store than its credential's"));
    bring_online(&mut fleet, "fetch-1", "store-a");
    assert_eq!(fleet.robot_states().len(), 1);
}

#[test]
fn a_pause_or_resume_that_was_lost_is_given_again_while_the_robot_disagrees() {
    let mut fleet = fleet_with_program();
    bring_online(&mut fleet, "fetch-1", "store-a");
    let commands = |out: &[Outbound]| out.iter().map(|o| o.command.clone()).collect::<Vec<_>>();
    let (reply, out) = fleet.handle_request(Request::PauseRobot(rid("fetch-1")), T0);
    assert_eq!((reply, commands(&out)), (Reply::Done, vec![Command::Pause]));
    // The pause was dropped on its way: the robot keeps saying it is idle.
    let at = |seq: u64, ms: TimestampMs, status: RobotStatus| RobotState { status, at_ms: ms, ..idle("fetch-1", "store-a", seq) };
    assert!(commands(&fleet.on_state(&sid("store-a"), &rid("fetch-1"), at(2, T0 + 5_000, RobotStatus::Idle), T0 + 5_000)).is_empty());
    let again = fleet.on_state(&sid("store-a"), &rid("fetch-1"), at(3, T0 + 10_000, RobotStatus::Idle), T0 + 10_000);
    assert_eq!(commands(&again), vec![Command::Pause]);
    // Paused now: nothing more, however long it stays so.
    assert!(commands(&fleet.on_state(&sid("store-a"), &rid("fetch-1"), at(4, T0 + 30_000, RobotStatus::Paused), T0 + 30_000)).is_empty());
    // Resumed by the operator, the resume lost: given again 10 s later.
    let (_, out) = fleet.handle_request(Request::ResumeRobot(rid("fetch-1")), T0 + 31_000);
    assert_eq!(commands(&out), vec![Command::Resume]);
    assert!(commands(&fleet.on_state(&sid("store-a"), &rid("fetch-1"), at(5, T0 + 32_000, RobotStatus::Paused), T0 + 32_000)).is_empty());
    let again = fleet.on_state(&sid("store-a"), &rid("fetch-1"), at(6, T0 + 41_000, RobotStatus::Paused), T0 + 41_000);
    assert_eq!(commands(&again), vec![Command::Resume]);
}
