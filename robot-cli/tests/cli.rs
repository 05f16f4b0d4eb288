//! The `robot-agent` binary as a robot's operator runs it: a depth file
//! perceived, clear errors for a bad file or a missing driver.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use robot_agent::perception::pcd::{self, Encoding};
use robot_agent::perception::OrganizedCloud;

fn robot_agent(args: &[&str]) -> std::process::Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_robot-agent"));
    command.args(args).env("RUST_LOG", "warn");
    test_support::run(command, Duration::from_secs(60))
}

fn real_frame() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../robot-agent/tests/data/real-kinect/frame_20121214T142255.814212.pcd")
}

#[test]
fn perceive_reads_the_real_kinect_frame_as_json() {
    let out = robot_agent(&["perceive", real_frame().to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert!(!value["surfaces"].as_array().unwrap().is_empty(), "{value}");
    assert!(value["objects"].as_array().unwrap().len() >= 2, "the laptop and the box: {value}");
    assert!(value["ms_median"].as_f64().unwrap() > 0.0);
}

#[test]
fn a_cloud_in_millimetres_is_named_with_its_file() {
    let dir = tempfile::tempdir().unwrap();
    let real = pcd::read(&real_frame()).unwrap();
    let millimetres = OrganizedCloud { points: real.points.iter().map(|p| p.map(|v| v * 1000.0)).collect(), ..real };
    let file = dir.path().join("in-millimetres.pcd");
    pcd::write(&file, &millimetres, Encoding::Binary).unwrap();
    let out = robot_agent(&["perceive", file.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("in-millimetres.pcd") && stderr.contains("millimetres, not metres"), "{stderr}");
}

#[test]
fn run_without_devices_or_identity_says_what_is_missing() {
    let out = robot_agent(&["run"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("choose the robot's devices"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = robot_agent(&["run", "--sim"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--credentials DIR"), "{}", String::from_utf8_lossy(&out.stderr));
}
