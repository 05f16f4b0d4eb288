//! Wire-format tests: proptest round-trips for every message direction,
//! golden bytes that pin the encoding, and strict rejection of bad input.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use proptest::prelude::*;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, ProgramSummary, Reply};
use protocol::messages::coordinator_to_robot::{Command, TeachRequest};
use protocol::messages::robot_to_coordinator::{AuditFindings, JobEvent, JobReport, RobotMessage, SlotIndex, TeachErrorKind, TeachReply};
use protocol::teach::{Constraints, GapClass, Observation, Parameter, Placement, RowClass, TeachStep, TeachSuggestion, TeachView, Value};
use protocol::*;

fn id_string() -> impl Strategy<Value = String> {
    "[a-z0-9][a-z0-9._-]{0,20}"
}
fn robot_id() -> impl Strategy<Value = RobotId> {
    id_string().prop_map(|s| RobotId::new(s).unwrap())
}
fn store_id() -> impl Strategy<Value = StoreId> {
    id_string().prop_map(|s| StoreId::new(s).unwrap())
}
fn job_id() -> impl Strategy<Value = JobId> {
    id_string().prop_map(|s| JobId::new(s).unwrap())
}
fn program_id() -> impl Strategy<Value = ProgramId> {
    id_string().prop_map(|s| ProgramId::new(s).unwrap())
}

fn arrangement() -> impl Strategy<Value = Arrangement> {
    (
        prop_oneof![(1u8..=12).prop_map(Rows::Count), Just(Rows::FillDepth)],
        1u8..=7,
        1u8..=5,
        0.0f32..0.3,
        0.0f32..0.3,
        prop_oneof![Just(Layout::Grid), Just(Layout::OffGrid)],
        prop_oneof![Just(LabelOrientation::Any), Just(LabelOrientation::Front)],
    )
        .prop_map(|(rows, columns, stacks, rg, cg, layout, label)| Arrangement {
            rows,
            columns,
            stacks,
            row_gap: Gap(rg),
            column_gap: Gap(cg),
            layout,
            label,
        })
}

fn product() -> impl Strategy<Value = Product> {
    (0.02f64..0.3, 0.02f64..0.3, 0.02f64..0.3, any::<bool>()).prop_map(|(w, d, h, round)| {
        if round {
            Product::new("can", Shape::Cylinder, w, w, h).unwrap()
        } else {
            Product::new("box", Shape::Box, w, d, h).unwrap()
        }
    })
}

fn step() -> impl Strategy<Value = ActionStep> {
    (
        prop_oneof![
            Just(Landmark::Shelf),
            Just(Landmark::PickStation),
            (-1i8..=1, 1i8..=2, 0i8..=1).prop_map(|(row, column, stack)| Landmark::PlacedObject { row, column: -column, stack }),
        ],
        (-0.5f64..0.5, -0.5f64..0.5, -0.5f64..0.5, -3.0f64..3.0, -1.5f64..1.5, -3.0f64..3.0),
        any::<bool>(),
    )
        .prop_map(|(landmark, (x, y, z, r, p, yaw), closed)| ActionStep {
            landmark,
            pose: Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(r, p, yaw)),
            gripper: if closed { GripperState::Closed } else { GripperState::Open },
        })
}

fn program() -> impl Strategy<Value = ShelfProgram> {
    (program_id(), 1u32..100, product(), arrangement(), prop::collection::vec(step(), 1..6), robot_id(), store_id(), any::<u64>()).prop_map(
        |(id, version, product, mut goal, steps, robot, store, at)| {
            if !product.shape.stackable() {
                goal.stacks = 1;
            }
            ShelfProgram {
                id,
                version,
                product,
                goal,
                actions: vec![Action { name: "place".into(), primitives: vec![Primitive::Pick, Primitive::PlaceFront], steps }],
                provenance: Provenance { robot, store, taught_at_ms: at, parent_version: version.checked_sub(1).filter(|v| *v > 0) },
            }
        },
    )
}

fn shelf() -> impl Strategy<Value = ShelfLocation> {
    (any::<u16>(), any::<u16>(), any::<u8>(), 0.2f64..3.0, 0.1f64..1.0, 0.1f64..1.0).prop_map(|(aisle, bay, board, w, d, c)| ShelfLocation {
        aisle,
        bay,
        board,
        geometry: ShelfGeometry { width_m: w, depth_m: d, clearance_m: c },
    })
}

fn quantity() -> impl Strategy<Value = Quantity> {
    prop_oneof![(1u16..=420).prop_map(Quantity::Items), Just(Quantity::Fill)]
}

fn restock_job() -> impl Strategy<Value = RestockJob> {
    (job_id(), store_id(), shelf(), program_id(), 1u32..50, quantity(), 0u8..=9, any::<u64>()).prop_map(
        |(id, store, shelf, pid, v, quantity, priority, created_ms)| RestockJob {
            id,
            store,
            shelf,
            program: ProgramRef { id: pid, version: v },
            quantity,
            priority,
            created_ms,
            not_before_ms: None,
            deadline_ms: Some(created_ms.saturating_add(60_000)),
        },
    )
}

fn robot_state() -> impl Strategy<Value = RobotState> {
    (robot_id(), store_id(), 0usize..6, 0.0f32..=1.0, proptest::option::of((job_id(), 1u32..9)), 0u16..=420, any::<u64>(), any::<u64>()).prop_map(
        |(robot, store, status, battery, current_job, total, seq, at_ms)| RobotState {
            robot,
            store,
            status: [RobotStatus::Idle, RobotStatus::Working, RobotStatus::Paused, RobotStatus::Charging, RobotStatus::Fault, RobotStatus::Offline][status],
            battery,
            current_job,
            progress: Progress { placed: total / 2, total },
            seq,
            at_ms,
            aisle: 3,
            capabilities: Capabilities::fetch(),
        },
    )
}

fn robot_message() -> impl Strategy<Value = RobotMessage> {
    let event = prop_oneof![
        (0u16..=420).prop_map(|total| JobEvent::Started { total }),
        (1u16..=420, 0u8..5).prop_map(|(total, s)| JobEvent::Placed { slot: SlotIndex { row: s, column: s, stack: 0 }, placed: total, total }),
        (0u16..=420).prop_map(|placed| JobEvent::Completed { placed }),
        ("[a-z ]{1,40}", 0u16..=420).prop_map(|(reason, placed)| JobEvent::Failed { reason: format!("x{reason}"), placed }),
        (0u16..=420).prop_map(|placed| JobEvent::Cancelled { placed }),
        prop::collection::vec((0u8..3, 0u8..7, 0u8..5), 0..10)
            .prop_map(|slots| JobEvent::Audited { empty: slots.into_iter().map(|(row, column, stack)| SlotIndex { row, column, stack }).collect() }),
        (prop::collection::vec((0u8..3, 0u8..7, 0u8..5), 0..10), 0usize..4, any::<u16>()).prop_map(|(slots, split, foreign)| {
            let slots: Vec<SlotIndex> = slots.into_iter().map(|(row, column, stack)| SlotIndex { row, column, stack }).collect();
            let (empty, rest) = slots.split_at(split.min(slots.len()));
            let (hidden, rest) = rest.split_at(rest.len() / 3);
            let (off_slot, label_turned) = rest.split_at(rest.len() / 2);
            JobEvent::Inspected(AuditFindings {
                empty: empty.to_vec(),
                hidden: hidden.to_vec(),
                off_slot: off_slot.to_vec(),
                foreign,
                label_turned: label_turned.to_vec(),
            })
        }),
    ];
    prop_oneof![
        robot_state().prop_map(RobotMessage::State),
        (robot_id(), job_id(), 1u32..9, any::<u32>(), event).prop_map(|(robot, job, attempt, seq, event)| RobotMessage::Job(JobReport {
            robot,
            job,
            attempt,
            seq,
            event
        })),
    ]
}

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        (restock_job(), 1u32..9, any::<u64>()).prop_map(|(job, attempt, assigned_at_us)| Command::Assign { job, attempt, assigned_at_us }),
        (job_id(), 1u32..9).prop_map(|(job, attempt)| Command::Cancel { job, attempt }),
        Just(Command::Pause),
        Just(Command::Resume),
    ]
}

fn job_spec() -> impl Strategy<Value = JobSpec> {
    (store_id(), shelf(), program_id(), proptest::option::of(1u32..9), quantity(), 0u8..=9).prop_map(
        |(store, shelf, program, program_version, quantity, priority)| JobSpec {
            store,
            shelf,
            program,
            program_version,
            quantity,
            priority,
            not_before_ms: None,
            deadline_ms: None,
        },
    )
}

fn request() -> impl Strategy<Value = Request> {
    prop_oneof![
        (program_id(), product(), arrangement(), prop::collection::vec(step(), 1..3), robot_id(), store_id()).prop_map(
            |(program, product, goal, steps, robot, store)| {
                Request::StoreTaught(TaughtGoal {
                    program,
                    product,
                    goal,
                    actions: vec![Action { name: "place".into(), primitives: vec![Primitive::Pick], steps }],
                    robot,
                    store,
                    reach: reach_report(1),
                })
            }
        ),
        program().prop_map(Request::UploadProgram),
        (program_id(), proptest::option::of(1u32..9)).prop_map(|(id, version)| Request::GetProgram { id, version }),
        Just(Request::ListPrograms),
        job_spec().prop_map(Request::SubmitJob),
        job_id().prop_map(Request::GetJob),
        (any::<u32>(), 1u32..=500, prop::option::of(store_id()), prop::option::of(0usize..6), prop::option::of(any::<u16>())).prop_map(
            |(offset, limit, store, state, aisle)| Request::ListJobs(JobQuery {
                state: state.map(|k| JobStateKind::ALL[k]),
                store,
                aisle,
                offset,
                limit,
                ..JobQuery::default()
            })
        ),
        job_id().prop_map(Request::CancelJob),
        Just(Request::ListRobots),
        robot_id().prop_map(Request::PauseRobot),
        robot_id().prop_map(Request::ResumeRobot),
        program_id().prop_map(Request::ListProgramVersions),
        Just(Request::GetPrior),
        (store_id(), any::<u16>(), any::<u16>(), any::<u8>()).prop_map(|(store, aisle, bay, board)| Request::ProgramsAtShelf { store, aisle, bay, board }),
        (prop::option::of(store_id()), prop::option::of(any::<u16>()), prop::option::of(0.0f32..=1.0), any::<u32>(), 1u32..=500)
            .prop_map(|(store, aisle, below, offset, limit)| Request::ListShelves(ShelfQuery { store, aisle, below, offset, limit, ..ShelfQuery::default() })),
        (store_id(), any::<u16>(), any::<u16>(), any::<u8>()).prop_map(|(store, aisle, bay, board)| Request::GetShelf(ShelfId { store, aisle, bay, board })),
        (prop::option::of(store_id()), 1u32..=500).prop_map(|(store, limit)| Request::Scan(ShelfQuery { store, limit, ..ShelfQuery::default() })),
        (program_id(), 1u32..9).prop_map(|(id, version)| Request::GetReach(ProgramRef { id, version })),
    ]
}

fn shelf_record() -> impl Strategy<Value = ShelfRecord> {
    (store_id(), any::<u16>(), program_id(), prop::collection::vec((0u8..3, 0u8..7, 0u8..5), 0..10), proptest::option::of((job_id(), robot_id()))).prop_map(
        |(store, aisle, program, filled, seen)| {
            let mut shelf = ShelfRecord {
                id: ShelfId { store, aisle, bay: 2, board: 1 },
                geometry: ShelfGeometry::default(),
                program: ProgramRef { id: program, version: 1 },
                product: "tin can".into(),
                slots: 105,
                filled: Vec::new(),
                fill_ratio: 0.0,
                seen_ms: 7,
                seen_by: seen.clone().map(|(job, robot)| SeenBy::Job { job, robot }),
                active_job: seen.map(|(job, _)| job),
                hidden: vec![SlotIndex { row: 0, column: 1, stack: 0 }],
                off_slot: Vec::new(),
                foreign: aisle % 3,
                label_turned: vec![SlotIndex { row: 0, column: 2, stack: 0 }; usize::from(aisle % 2)],
            };
            shelf.set_filled(filled.into_iter().map(|(row, column, stack)| SlotIndex { row, column, stack }).collect());
            shelf
        },
    )
}

fn job_record() -> impl Strategy<Value = JobRecord> {
    (restock_job(), robot_id(), any::<u64>()).prop_map(|(job, robot, at)| {
        let mut record = JobRecord::queued(job, at);
        record.attempt = 1;
        record.transition(JobState::Assigned { robot: robot.clone(), attempt: 1 }, at + 1);
        record.transition(JobState::Running { robot, attempt: 1 }, at + 2);
        record
    })
}

fn reply() -> impl Strategy<Value = Reply> {
    prop_oneof![
        (program_id(), 1u32..9).prop_map(|(id, version)| Reply::ProgramStored(ProgramRef { id, version })),
        program().prop_map(Reply::Program),
        (program_id(), arrangement()).prop_map(|(id, goal)| Reply::Programs(vec![ProgramSummary { id, latest_version: 2, product: "can".into(), goal }])),
        job_id().prop_map(Reply::JobAccepted),
        job_record().prop_map(Reply::Job),
        prop::collection::vec(job_record(), 0..3).prop_map(|jobs| Reply::Jobs(JobPage { total: jobs.len() as u32, offset: 0, jobs })),
        prop::collection::vec(robot_state(), 0..3).prop_map(Reply::Robots),
        Just(Reply::Done),
        "[a-z ]{0,30}".prop_map(|message| Reply::Error { kind: ErrorKind::NotFound, message }),
        shelf_record().prop_map(Reply::Shelf),
        prop::collection::vec(job_id(), 0..5).prop_map(Reply::Queued),
        (0u8..5).prop_map(|n| Reply::Reach(reach_report(n))),
        prop::collection::vec(shelf_record(), 0..3).prop_map(|shelves| Reply::Shelves(ShelfPage {
            total: shelves.len() as u32,
            offset: 0,
            shelves,
            attention: Vec::new()
        })),
    ]
}

fn placement() -> impl Strategy<Value = Placement> {
    (0.0f64..2.0, 0.0f64..1.0, -3.0f64..3.0, 0u8..5).prop_map(|(x, y, theta, stack)| Placement { x, y, theta, stack })
}

fn teach_step() -> impl Strategy<Value = TeachStep> {
    prop_oneof![
        placement().prop_map(TeachStep::Demonstrate),
        Just(TeachStep::Undo),
        (1u8..=7).prop_map(|n| TeachStep::Specify { parameter: Parameter::Columns, value: Value::Count(n) }),
        Just(TeachStep::Specify { parameter: Parameter::Rows, value: Value::Rows(RowClass::Fill) }),
        Just(TeachStep::Specify { parameter: Parameter::RowGap, value: Value::Gap(GapClass::Spaced) }),
        Just(TeachStep::Unspecify(Parameter::Layout)),
        (0u8..4).prop_map(TeachStep::Select),
        Just(TeachStep::Confirm),
    ]
}

/// A reach check naming `unreached` slots of a 24-slot goal.
fn reach_report(unreached: u8) -> ReachReport {
    ReachReport {
        shelf: ShelfGeometry::default(),
        slots: 24,
        unreached: (0..unreached)
            .map(|i| UnreachedSlot {
                row: 3,
                column: i,
                stack: 0,
                x_m: 0.1 * f32::from(i),
                y_m: 0.35,
                reason: "pick, place from the front: out of reach".into(),
            })
            .collect(),
        checked: true,
        accepted_partial: unreached > 0,
        actions: vec![
            ActionOrigin { name: "place_front".into(), source: ActionSource::ShapeLibrary },
            ActionOrigin { name: "place_top".into(), source: ActionSource::AddedByTeacher },
        ],
    }
}

fn teach_request() -> impl Strategy<Value = TeachRequest> {
    prop_oneof![
        (any::<u64>(), product()).prop_map(|(session, product)| TeachRequest::Start { session, product, shelf: ShelfGeometry::default() }),
        (any::<u64>(), teach_step()).prop_map(|(session, step)| TeachRequest::Step { session, step }),
        any::<u64>().prop_map(|session| TeachRequest::View { session }),
        any::<u64>().prop_map(|session| TeachRequest::Close { session }),
        (any::<u64>(), any::<bool>()).prop_map(|(session, accept_partial)| TeachRequest::Confirm { session, accept_partial }),
        (any::<u64>(), 0usize..4).prop_map(|(session, i)| TeachRequest::AddAction { session, action: LibraryAction::ALL[i] }),
    ]
}

fn teach_view() -> impl Strategy<Value = TeachView> {
    (prop::collection::vec((arrangement(), 0.0f64..1.0), 0..=4), prop::collection::vec(placement(), 0..10), any::<u32>(), prop::option::of(arrangement()))
        .prop_map(|(suggestions, placements, steps, confirmed)| TeachView {
            observation: Observation { objects: placements.len() as u16, rows: 1, columns: 2, stacks: 1, ..Observation::default() },
            constraints: Constraints { columns: Some(2), ..Constraints::default() },
            suggestions: suggestions.into_iter().map(|(arrangement, probability)| TeachSuggestion { arrangement, probability }).collect(),
            ambiguous: vec![Parameter::Rows, Parameter::Stacks],
            remaining: 12,
            steps,
            placements,
            confirmed,
        })
}

fn teach_reply() -> impl Strategy<Value = TeachReply> {
    let view = teach_view();
    let confirmed = (teach_view(), arrangement(), prop::collection::vec(step(), 1..4), 0u8..5).prop_map(|(mut view, goal, steps, unreached)| {
        view.confirmed = Some(goal);
        TeachReply::Confirmed { view, actions: vec![Action { name: "place".into(), primitives: vec![Primitive::Pick], steps }], reach: reach_report(unreached) }
    });
    let unreachable = (teach_view(), 1u8..5).prop_map(|(view, unreached)| TeachReply::Unreachable { view, reach: reach_report(unreached) });
    prop_oneof![
        view.prop_map(TeachReply::View),
        confirmed,
        unreachable,
        Just(TeachReply::Closed),
        "[a-z][a-z ]{0,29}".prop_map(|message| TeachReply::Error { kind: TeachErrorKind::Refused, message }),
    ]
}

proptest! {
    #[test]
    fn teach_requests_round_trip(msg in teach_request()) {
        prop_assert!(msg.validate().is_ok(), "{:?}", msg.validate());
        let bytes = encode(&msg);
        prop_assert_eq!(decode_valid::<TeachRequest>(&bytes).unwrap(), msg);
    }

    #[test]
    fn teach_replies_round_trip(msg in teach_reply()) {
        prop_assert!(msg.validate().is_ok(), "{:?}", msg.validate());
        let bytes = encode(&msg);
        prop_assert_eq!(decode_valid::<TeachReply>(&bytes).unwrap(), msg);
    }

    #[test]
    fn robot_messages_round_trip(msg in robot_message()) {
        prop_assert!(msg.validate().is_ok(), "{:?}", msg.validate());
        let bytes = encode(&msg);
        prop_assert_eq!(decode_valid::<RobotMessage>(&bytes).unwrap(), msg);
    }

    #[test]
    fn commands_round_trip(msg in command()) {
        prop_assert!(msg.validate().is_ok(), "{:?}", msg.validate());
        let bytes = encode(&msg);
        prop_assert_eq!(decode_valid::<Command>(&bytes).unwrap(), msg);
    }

    #[test]
    fn requests_round_trip(msg in request()) {
        prop_assert!(msg.validate().is_ok(), "{:?}", msg.validate());
        let bytes = encode(&msg);
        prop_assert_eq!(decode_valid::<Request>(&bytes).unwrap(), msg);
    }

    #[test]
    fn replies_round_trip(msg in reply()) {
        prop_assert!(msg.validate().is_ok(), "{:?}", msg.validate());
        let bytes = encode(&msg);
        prop_assert_eq!(decode_valid::<Reply>(&bytes).unwrap(), msg);
    }

    /// Arbitrary bytes never panic the decoder, whatever the type.
    #[test]
    fn random_bytes_never_panic(mut bytes in prop::collection::vec(any::<u8>(), 0..300), keep_header in any::<bool>()) {
        if keep_header && bytes.len() >= 3 {
            bytes[0] = b'S';
            bytes[1] = b'F';
            bytes[2] = PROTOCOL_VERSION;
        }
        let _ = decode_valid::<RobotMessage>(&bytes);
        let _ = decode_valid::<Command>(&bytes);
        let _ = decode_valid::<Request>(&bytes);
        let _ = decode_valid::<Reply>(&bytes);
        let _ = decode_valid::<TeachRequest>(&bytes);
        let _ = decode_valid::<TeachReply>(&bytes);
    }

    /// Every strict prefix of a valid message is rejected.
    #[test]
    fn truncated_messages_are_rejected(msg in command()) {
        let bytes = encode(&msg);
        for cut in 0..bytes.len() {
            prop_assert!(decode::<Command>(&bytes[..cut]).is_err());
        }
    }
}

fn version_digest() -> impl Strategy<Value = protocol::messages::site_to_site::VersionDigest> {
    (program_id(), 1u32..9, any::<[u8; 32]>()).prop_map(|(program, version, digest)| protocol::messages::site_to_site::VersionDigest {
        program,
        version,
        digest,
    })
}

fn site_message() -> impl Strategy<Value = protocol::messages::site_to_site::SiteMessage> {
    use protocol::messages::site_to_site::*;
    prop_oneof![
        (store_id(), any::<u64>(), any::<u32>(), any::<[u8; 32]>(), any::<u64>()).prop_map(|(site, sent_ms, versions, digest, prior_revision)| {
            SiteMessage::Announce(SiteAnnounce { site, sent_ms, library: LibraryFingerprint { versions, digest }, prior_revision, summaries: vec![] })
        }),
        Just(SiteMessage::Version(protocol::samples::cereal_boxes_program())),
    ]
}

fn site_query() -> impl Strategy<Value = protocol::messages::site_to_site::SiteQuery> {
    use protocol::messages::site_to_site::*;
    prop_oneof![Just(SiteQuery::Index), Just(SiteQuery::Prior), prop::collection::vec(version_digest(), 0..8).prop_map(SiteQuery::Versions)]
}

fn site_reply() -> impl Strategy<Value = protocol::messages::site_to_site::SiteReply> {
    use protocol::messages::site_to_site::*;
    prop_oneof![
        prop::collection::vec(version_digest(), 0..8).prop_map(SiteReply::Index),
        (store_id(), any::<u64>(), prop::collection::vec(any::<u32>(), 0..8)).prop_map(|(site, revision, counts)| SiteReply::Prior(SiteCounts {
            site,
            revision,
            counts
        })),
        "[a-z ]{0,20}".prop_map(SiteReply::Refused),
    ]
}

proptest! {
    #[test]
    fn site_messages_queries_and_replies_round_trip(message in site_message(), query in site_query(), reply in site_reply()) {
        prop_assert_eq!(decode_valid::<protocol::messages::site_to_site::SiteMessage>(&encode(&message)).unwrap(), message);
        prop_assert_eq!(decode_valid::<protocol::messages::site_to_site::SiteQuery>(&encode(&query)).unwrap(), query);
        prop_assert_eq!(decode_valid::<protocol::messages::site_to_site::SiteReply>(&encode(&reply)).unwrap(), reply);
    }
}

fn golden_state() -> RobotMessage {
    RobotMessage::State(RobotState {
        robot: RobotId::new("r1").unwrap(),
        store: StoreId::new("s1").unwrap(),
        status: RobotStatus::Working,
        battery: 0.5,
        current_job: Some((JobId::new("j1").unwrap(), 2)),
        progress: Progress { placed: 3, total: 8 },
        seq: 300,
        at_ms: 1_700_000_000_000,
        aisle: 4,
        capabilities: Capabilities { max_grasp_m: 0.1, primitives: vec![Primitive::Pick, Primitive::PushLeft] },
    })
}

/// Pins the wire format: a change here is a protocol change and needs a
/// new PROTOCOL_VERSION.
#[test]
fn golden_bytes_pin_the_wire_format() {
    let bytes = encode(&golden_state());
    let expected: &[u8] = &[
        b'S', b'F', 4, // magic and version
        0, // RobotMessage::State
        2, b'r', b'1', // robot
        2, b's', b'1', // store
        1,    // RobotStatus::Working
        0x00, 0x00, 0x00, 0x3f, // battery 0.5f32, little endian
        1, 2, b'j', b'1', 2, // Some(("j1", 2))
        3, 8, // progress
        0xac, 0x02, // seq 300 varint
        0x80, 0xd0, 0x95, 0xff, 0xbc, 0x31, // at_ms varint
        4,    // aisle
        0xcd, 0xcc, 0xcc, 0x3d, // max_grasp_m 0.1f32, little endian
        2, 0, 3, // primitives: [Pick, PushLeft]
    ];
    assert_eq!(bytes, expected, "got {bytes:?}");

    let cancel = encode(&Command::Cancel { job: JobId::new("j9").unwrap(), attempt: 3 });
    assert_eq!(cancel, [b'S', b'F', 4, 1, 2, b'j', b'9', 3]);

    let select = encode(&TeachRequest::Step { session: 300, step: TeachStep::Select(2) });
    // TeachRequest::Step, session 300 varint, TeachStep::Select, index.
    assert_eq!(select, [b'S', b'F', 4, 1, 0xac, 0x02, 4, 2]);
    let columns = encode(&TeachStep::Specify { parameter: Parameter::Columns, value: Value::Count(3) });
    assert_eq!(columns, [b'S', b'F', 4, 2, 1, 1, 3]);

    // An audit's findings end with the slots whose label is turned away.
    let slot = SlotIndex { row: 1, column: 2, stack: 0 };
    let findings = AuditFindings { empty: vec![], hidden: vec![], off_slot: vec![], foreign: 300, label_turned: vec![slot] };
    let inspected = encode(&JobEvent::Inspected(findings));
    // JobEvent::Inspected, three empty lists, foreign 300 varint, one slot.
    assert_eq!(inspected, [b'S', b'F', 4, 6, 0, 0, 0, 0xac, 0x02, 1, 1, 2, 0]);
}

#[test]
fn teaching_steps_out_of_bounds_are_rejected() {
    let bad = [
        TeachStep::Select(4),
        TeachStep::Specify { parameter: Parameter::Columns, value: Value::Count(8) },
        TeachStep::Specify { parameter: Parameter::Stacks, value: Value::Gap(GapClass::Touching) },
        TeachStep::Demonstrate(Placement { x: f64::NAN, y: 0.0, theta: 0.0, stack: 0 }),
        TeachStep::Demonstrate(Placement { x: 0.1, y: 0.1, theta: 0.0, stack: 5 }),
    ];
    for step in bad {
        let bytes = encode(&TeachRequest::Step { session: 1, step });
        assert!(decode_valid::<TeachRequest>(&bytes).is_err(), "{step:?} accepted");
    }
}

#[test]
fn decode_rejects_bad_headers_and_trailing_bytes() {
    let mut bytes = encode(&golden_state());
    assert!(matches!(decode::<RobotMessage>(&bytes[..2]), Err(WireError::Truncated { .. })));
    bytes.push(0);
    assert!(matches!(decode::<RobotMessage>(&bytes), Err(WireError::TrailingBytes { count: 1 })));
    bytes.pop();
    bytes[2] = 99;
    assert!(matches!(decode::<RobotMessage>(&bytes), Err(WireError::UnsupportedVersion { found: 99 })));
    bytes[0] = b'X';
    assert!(matches!(decode::<RobotMessage>(&bytes), Err(WireError::BadMagic)));
    let huge = vec![0u8; MAX_MESSAGE_BYTES + 1];
    assert!(matches!(decode::<RobotMessage>(&huge), Err(WireError::TooLarge { .. })));
}

#[test]
fn decode_valid_rejects_semantically_invalid_messages() {
    let RobotMessage::State(mut state) = golden_state() else { unreachable!() };
    state.battery = f32::NAN;
    let bytes = encode(&RobotMessage::State(state.clone()));
    assert!(matches!(decode_valid::<RobotMessage>(&bytes), Err(WireError::Invalid(_))));
    state.battery = 0.5;
    state.progress = Progress { placed: 9, total: 8 };
    let bytes = encode(&RobotMessage::State(state));
    assert!(matches!(decode_valid::<RobotMessage>(&bytes), Err(WireError::Invalid(_))));
}
