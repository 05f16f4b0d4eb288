//! A shelf's fill over time, and the charts' sampled series.
use super::tests::*;
use super::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::{JobEvent, SlotIndex};
use protocol::*;

fn shelf_a() -> ShelfId {
    ShelfId { store: sid("store-a"), aisle: 1, bay: 1, board: 1 }
}

fn shelf_history(fleet: &mut Fleet, id: ShelfId) -> ShelfHistory {
    match fleet.handle_request(Request::GetShelfHistory(id), T0).0 {
        Reply::ShelfHistory(history) => history,
        other => panic!("{other:?}"),
    }
}

fn charts(fleet: &mut Fleet, store: Option<&str>, last: Option<u32>) -> FleetHistory {
    match fleet.handle_request(Request::GetFleetHistory { store: store.map(sid), last }, T0).0 {
        Reply::FleetHistory(history) => history,
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_shelf_keeps_its_fill_over_jobs_and_audits_across_a_restart() {
    let mut fleet = fleet_with_program();
    let fill = submit(&mut fleet, "store-a", 1, T0);
    bring_online(&mut fleet, "fetch-1", "store-a");
    fleet.dispatch(T0);
    let placed = |column, n| JobEvent::Placed { slot: SlotIndex { row: 0, column, stack: 0 }, placed: n, total: 3 };
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &fill, 1, JobEvent::Started { total: 3 }), T0 + 1);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &fill, 1, placed(0, 1)), T0 + 2);
    deliver(&mut fleet, &rid("fetch-1"), report("fetch-1", &fill, 1, JobEvent::Completed { placed: 3 }), T0 + 3);
    // An audit finds two of three gone.
    let Reply::Queued(audits) = fleet.handle_request(Request::Scan(ShelfQuery { store: Some(sid("store-a")), limit: 10, ..Default::default() }), T0 + 4).0
    else {
        panic!()
    };
    fleet.on_state(&sid("store-a"), &rid("fetch-1"), idle("fetch-1", "store-a", 2), T0 + 4);
    fleet.dispatch(T0 + 5);
    let empty = vec![SlotIndex { row: 0, column: 0, stack: 0 }, SlotIndex { row: 0, column: 2, stack: 0 }];
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &audits[0], 1, JobEvent::Audited { empty }), T0 + 6);

    let history = shelf_history(&mut fleet, shelf_a());
    let fills: Vec<(TimestampMs, u16, u16)> = history.points.iter().map(|p| (p.at_ms, p.filled, p.slots)).collect();
    assert_eq!(fills, [(T0, 0, 3), (T0 + 2, 1, 3), (T0 + 3, 2, 3), (T0 + 3, 3, 3), (T0 + 6, 1, 3)], "made, each placement, the audit");
    assert_eq!(history.points[4].seen_by, Some(SeenBy::Audit { job: audits[0].clone(), robot: rid("fetch-1") }));

    // The history is kept with the shelf.
    let mut restarted = Fleet::load(fleet.storage.clone(), rules(), Arc::default(), T0 + 7).unwrap();
    assert_eq!(shelf_history(&mut restarted, shelf_a()), history);
    // A shelf no job has stocked has none.
    let other = ShelfId { aisle: 9, ..shelf_a() };
    assert!(matches!(restarted.handle_request(Request::GetShelfHistory(other), T0).0, Reply::Error { kind: ErrorKind::NotFound, .. }));
}

#[test]
fn the_charts_sample_each_store_and_robot_on_one_clock_and_stay_bounded() {
    let interval = 1_000;
    let mut fleet = fleet_with_rules(FleetRules { history_interval_ms: interval, history_samples: 4, ..rules() });
    // Before anything: one sample per store of the layouts, no shelf yet.
    fleet.tick(T0);
    let first = charts(&mut fleet, None, None);
    assert_eq!((first.samples, first.first_ms, first.interval_ms), (1, T0, interval));
    assert_eq!(first.stores.iter().map(|s| (s.store.as_str(), s.fill_pct[0])).collect::<Vec<_>>(), [("store-a", None), ("store-b", None)]);
    assert!(first.robots.is_empty());

    // A robot comes, a job places one item of three; the next tick
    // within the interval takes no sample.
    bring_online(&mut fleet, "fetch-1", "store-a");
    let job = submit(&mut fleet, "store-a", 1, T0);
    fleet.dispatch(T0);
    fleet.on_report(&rid("fetch-1"), report("fetch-1", &job, 1, JobEvent::Started { total: 3 }), T0 + 1);
    fleet.on_report(
        &rid("fetch-1"),
        report("fetch-1", &job, 1, JobEvent::Placed { slot: SlotIndex { row: 0, column: 0, stack: 0 }, placed: 1, total: 3 }),
        T0 + 2,
    );
    fleet.tick(T0 + interval / 2);
    assert_eq!(charts(&mut fleet, None, None).samples, 1);
    fleet.tick(T0 + interval);
    let second = charts(&mut fleet, Some("store-a"), None);
    assert_eq!(second.samples, 2);
    let store_a = &second.stores[..];
    assert_eq!(store_a.len(), 1, "one store asked for");
    assert_eq!(store_a[0].fill_pct, [None, Some(33.3)]);
    assert_eq!(store_a[0].placed, [0, 1], "the placement counted in the interval it happened");
    assert_eq!(second.robots.len(), 1);
    assert_eq!(second.robots[0].robot, rid("fetch-1"));
    assert_eq!(second.robots[0].battery_pct, [None, Some(100)], "padded before the robot came");

    // Offline: no charge. Past the capacity the oldest samples go.
    fleet.on_liveliness(sid("store-a"), rid("fetch-1"), false, T0 + interval + 1);
    for i in 2..=6 {
        fleet.tick(T0 + i * interval);
    }
    let bounded = charts(&mut fleet, None, None);
    assert_eq!((bounded.samples, bounded.first_ms), (4, T0 + 3 * interval));
    assert!(bounded.stores.iter().all(|s| s.fill_pct.len() == 4 && s.placed.len() == 4 && s.to_restock.len() == 4));
    assert!(bounded.robots.is_empty(), "a robot offline for the whole window is dropped");
    protocol::Validate::validate(&bounded).expect("every series as long as the samples");
    let newest = charts(&mut fleet, None, Some(2));
    assert_eq!((newest.samples, newest.first_ms), (2, T0 + 5 * interval));
    assert!(matches!(
        fleet.handle_request(Request::GetFleetHistory { store: Some(sid("store-zzz")), last: None }, T0).0,
        Reply::Error { kind: ErrorKind::NotFound, .. }
    ));
}
