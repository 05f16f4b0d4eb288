//! Fuzzing of every decoder that takes outside input.
//!
//! Each target is one function from bytes to nothing that feeds the bytes
//! to the product's own decoder, exactly as the product receives them, and
//! panics only on a real defect (a decoder panic, or a value that does not
//! survive its own encoding). The same functions run three ways:
//! - under libFuzzer (`bash fuzz/run`: coverage-instrumented, the `engine`
//!   feature), to search;
//! - as the test `corpus_replays`, over the committed corpus in
//!   `fuzz/corpus/<target>/`, in the normal test run;
//! - as a plain program over files given on its command line, to reproduce
//!   a crash (`cargo run -p fleet-fuzz --example fuzz_wire -- crash-…`).
//!
//! The targets are examples (`fuzz/examples/`), not binaries, because an
//! example's build resolves features with the dev-dependencies, as the
//! test build does: built as binaries they saw other features of `syn`,
//! `bitflags` and a few more, and cargo rebuilt zenoh for the fuzz step.
//!
//! Layout:
//! - [`wire`]: the wire directions (robot ↔ coordinator, client ↔
//!   coordinator) and the teaching exchange, chosen by the first byte.
//! - [`pcd`]: PCD files as `robot-agent perceive` reads them.
//! - [`point_cloud2`]: `sensor_msgs/PointCloud2` in ROS 1's serialization,
//!   as the ROS driver receives it, then converted to the pipeline's cloud.
//! - [`bundle`]: program bundles (`program import`, `POST
//!   /api/programs/import`).
//! - [`config`]: the coordinator's and the agent's JSON5 configuration.
//! - [`http`]: request bodies of every HTTP route that takes one, through
//!   the coordinator's real router.

pub mod http;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::messages::coordinator_to_robot::{Command, TeachRequest};
use protocol::messages::robot_to_coordinator::{RobotMessage, TeachReply};
use protocol::messages::site_to_site::{SiteMessage, SiteQuery, SiteReply};
use protocol::wire;

/// A target: bytes in, a panic only on a defect.
pub type Target = fn(&[u8]);

/// The targets by name, for the replayers and the corpus test.
pub const TARGETS: &[(&str, Target)] =
    &[("wire", wire), ("pcd", pcd), ("point_cloud2", point_cloud2), ("bundle", bundle), ("config", config), ("http", http::body)];

/// Decodes `bytes` as `T` the way receivers do; what decodes must encode
/// to bytes that decode to the same encoding again.
fn wire_round_trip<T: serde::Serialize + serde::de::DeserializeOwned + protocol::Validate>(bytes: &[u8]) {
    if let Ok(value) = wire::decode_valid::<T>(bytes) {
        let encoded = wire::encode(&value);
        let again: T = wire::decode(&encoded).expect("an encoded message decodes");
        assert_eq!(wire::encode(&again), encoded, "a decoded message does not survive its encoding");
    }
}

/// One wire frame; the first byte picks the direction (and, for teaching,
/// the exchange the coordinator forwards to a robot).
pub fn wire(data: &[u8]) {
    let Some((&direction, frame)) = data.split_first() else { return };
    match direction % 9 {
        0 => wire_round_trip::<RobotMessage>(frame),
        1 => wire_round_trip::<Command>(frame),
        2 => wire_round_trip::<Request>(frame),
        3 => wire_round_trip::<Reply>(frame),
        4 => wire_round_trip::<TeachRequest>(frame),
        5 => wire_round_trip::<TeachReply>(frame),
        // Between the sites of a chain.
        6 => wire_round_trip::<SiteMessage>(frame),
        7 => wire_round_trip::<SiteQuery>(frame),
        _ => wire_round_trip::<SiteReply>(frame),
    }
}

/// A PCD file (the reader takes a path, as the CLI gives it).
pub fn pcd(data: &[u8]) {
    thread_local! {
        static FILE: tempfile_path::Scratch = tempfile_path::Scratch::new("cloud.pcd");
    }
    FILE.with(|file| {
        if std::fs::write(file.path(), data).is_ok() {
            if let Ok((cloud, _)) = robot_agent::perception::pcd::read_with_viewpoint(file.path()) {
                assert_eq!(cloud.width * cloud.height, cloud.points.len(), "a cloud's shape matches its points");
            }
        }
    });
}

/// A ROS 1 `sensor_msgs/PointCloud2` message body, then the conversion the
/// driver applies.
pub fn point_cloud2(data: &[u8]) {
    let Ok(message) = roslibrust_serde_rosmsg::from_slice::<robot_ros::msgs::sensor_msgs::PointCloud2>(data) else { return };
    if let Ok(cloud) = robot_ros::cloud::from_ros(&message) {
        assert_eq!(cloud.width * cloud.height, cloud.points.len(), "a cloud's shape matches its points");
    }
}

/// A program bundle; what is accepted survives its own export.
pub fn bundle(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(bundle) = coordinator::bundle::ProgramBundle::from_json(text) {
        let again = coordinator::bundle::ProgramBundle::from_json(&bundle.to_json()).expect("an exported bundle imports");
        assert_eq!(again.programs.len(), bundle.programs.len());
    }
}

/// A configuration file; the first byte picks whose.
pub fn config(data: &[u8]) {
    let Some((&whose, rest)) = data.split_first() else { return };
    let Ok(text) = std::str::from_utf8(rest) else { return };
    match whose % 2 {
        0 => {
            if let Ok(config) = coordinator::CoordinatorConfig::from_json5(text) {
                // What parses also makes a Zenoh configuration or says why.
                let _ = config.zenoh_config(None);
            }
        }
        _ => {
            let _ = robot_agent::runtime::settings::AgentSettings::from_json5(text);
        }
    }
}

/// A scratch file per thread for decoders that read paths.
mod tempfile_path {
    use std::path::{Path, PathBuf};

    pub struct Scratch(PathBuf);

    impl Scratch {
        pub fn new(name: &str) -> Self {
            let dir = std::env::temp_dir().join(format!("fleet-fuzz-{}-{:?}", std::process::id(), std::thread::current().id()));
            let _ = std::fs::create_dir_all(&dir);
            Scratch(dir.join(name))
        }

        pub fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            if let Some(dir) = self.0.parent() {
                let _ = std::fs::remove_dir_all(dir);
            }
        }
    }
}

/// Runs `target` over each file named on the command line (a replayer's
/// `main` without the engine).
pub fn replay_files(target: Target) {
    for path in std::env::args_os().skip(1) {
        let data = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.to_string_lossy()));
        target(&data);
        println!("{}: ok", path.to_string_lossy());
    }
}
