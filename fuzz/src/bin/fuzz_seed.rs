//! Writes the seed corpus (`fuzz/corpus/<target>/seed-*`) from the
//! product's own encoders: valid inputs of every kind, from which the
//! fuzzer mutates. `cargo run -p fleet-fuzz --bin fuzz_seed -- fuzz/corpus`

use std::path::Path;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::messages::coordinator_to_robot::Command;
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport, RobotMessage, SlotIndex};
use protocol::*;
use robot_agent::perception::cloud::OrganizedCloud;
use robot_agent::perception::pcd::Encoding;

fn write(root: &Path, target: &str, name: &str, bytes: &[u8]) {
    let dir = root.join(target);
    std::fs::create_dir_all(&dir).expect("the corpus folder");
    std::fs::write(dir.join(format!("seed-{name}")), bytes).expect("a seed file");
}

fn with_selector(selector: u8, body: &[u8]) -> Vec<u8> {
    std::iter::once(selector).chain(body.iter().copied()).collect()
}

fn wire_seeds(root: &Path) {
    let program = samples::cereal_boxes_program();
    let (robot, store, job) = (RobotId::new("fetch-1").unwrap(), StoreId::new("store-a").unwrap(), JobId::new("j-1").unwrap());
    let state = RobotState {
        robot: robot.clone(),
        store: store.clone(),
        status: RobotStatus::Working,
        battery: 0.8,
        current_job: Some((job.clone(), 1)),
        progress: Progress { placed: 3, total: 12 },
        seq: 7,
        at_ms: 1_700_000_000_000,
        aisle: 2,
        capabilities: Capabilities { max_grasp_m: 0.1, primitives: vec![Primitive::Pick, Primitive::PushLeft] },
    };
    let report = |event| RobotMessage::Job(JobReport { robot: robot.clone(), job: job.clone(), attempt: 1, seq: 8, event });
    let robot_messages = [
        RobotMessage::State(state),
        report(JobEvent::Placed { slot: SlotIndex { row: 0, column: 1, stack: 0 }, placed: 2, total: 12 }),
        report(JobEvent::Completed { placed: 12 }),
        report(JobEvent::Skipped { slot: SlotIndex { row: 3, column: 0, stack: 0 }, reason: "no action reaches it".into() }),
    ];
    for (i, m) in robot_messages.iter().enumerate() {
        write(root, "wire", &format!("robot-{i}"), &with_selector(0, &wire::encode(m)));
    }
    write(root, "wire", "command-pause", &with_selector(1, &wire::encode(&Command::Pause)));
    let spec = samples::fill_spec("store-a", &program, 1);
    for (i, r) in [Request::ListRobots, Request::UploadProgram(program.clone()), Request::SubmitJob(spec)].iter().enumerate() {
        write(root, "wire", &format!("request-{i}"), &with_selector(2, &wire::encode(r)));
    }
    write(root, "wire", "reply-done", &with_selector(3, &wire::encode(&Reply::Done)));
}

fn cloud_seeds(root: &Path) {
    let points: Vec<[f32; 3]> = (0..12).map(|i| [0.1 * (i % 4) as f32, 0.05 * (i / 4) as f32, if i == 5 { f32::NAN } else { 0.9 }]).collect();
    let cloud = OrganizedCloud::new(4, 3, points);
    let file = std::env::temp_dir().join(format!("fuzz-seed-{}.pcd", std::process::id()));
    for (name, encoding) in [("ascii", Encoding::Ascii), ("binary", Encoding::Binary), ("compressed", Encoding::BinaryCompressed)] {
        robot_agent::perception::pcd::write(&file, &cloud, encoding).expect("a PCD writes");
        write(root, "pcd", name, &std::fs::read(&file).unwrap());
    }
    let _ = std::fs::remove_file(&file);
    let message = robot_ros::cloud::to_ros(&cloud, Default::default());
    // As the subscriber hands it to serde_rosmsg: the length, then the body.
    let body = roslibrust_serde_rosmsg::to_vec(&message).expect("a PointCloud2 serializes");
    write(root, "point_cloud2", "organized", &body);
    let one_row = robot_ros::cloud::to_ros(&OrganizedCloud::new(12, 1, cloud.points.clone()), Default::default());
    write(root, "point_cloud2", "one-row", &roslibrust_serde_rosmsg::to_vec(&one_row).unwrap());
    write(
        root,
        "point_cloud2",
        "empty",
        &roslibrust_serde_rosmsg::to_vec(&robot_ros::cloud::to_ros(&OrganizedCloud::new(0, 0, vec![]), Default::default())).unwrap(),
    );
}

fn text_seeds(root: &Path) {
    let program = samples::cereal_boxes_program();
    let bundle = coordinator::bundle::ProgramBundle::new(vec![program.clone()]).to_json();
    write(root, "bundle", "one", bundle.as_bytes());
    let mut v2 = program.clone();
    v2.version = 2;
    write(root, "bundle", "two-versions", coordinator::bundle::ProgramBundle::new(vec![program.clone(), v2]).to_json().as_bytes());
    write(root, "bundle", "empty", br#"{"format":"shelf-fleet-bundle/1","exported_at_ms":0,"programs":[]}"#);
    write(root, "config", "coordinator", &with_selector(0, coordinator::config::DEFAULT_CONFIG_FILE.as_bytes()));
    write(root, "config", "agent", &with_selector(1, robot_agent::runtime::settings::DEFAULT_SETTINGS_FILE.as_bytes()));
    write(root, "config", "coordinator-short", &with_selector(0, b"{ listen: ['tcp/127.0.0.1:0'], max_attempts: 2 }"));
    let spec = serde_json::to_vec(&samples::fill_spec("store-a", &program, 1)).unwrap();
    write(root, "http", "job", &with_selector(0, &spec));
    write(root, "http", "import", &with_selector(1, bundle.as_bytes()));
    write(
        root,
        "http",
        "store-layout",
        &with_selector(3, &serde_json::to_vec(&StoreLayout::uniform(StoreId::new("store-a").unwrap(), 2, 2, 2, ShelfGeometry::default())).unwrap()),
    );
    write(root, "http", "token", &with_selector(5, br#"{"name":"night-shift","role":"Viewer"}"#));
}

fn main() {
    let root = std::env::args_os().nth(1).map(std::path::PathBuf::from).unwrap_or_else(|| "fuzz/corpus".into());
    wire_seeds(&root);
    cloud_seeds(&root);
    text_seeds(&root);
    println!("seeds written under {}", root.display());
}
