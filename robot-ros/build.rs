//! Generates the Rust types of the vendored ROS 1 messages (`ros-msgs/`).
//!
//! Cargo reruns this script only when a file it names changes. roslibrust
//! lists its inputs, and that list holds a placeholder for builtin message
//! types under the system's temporary folder that never exists: naming it
//! made cargo rerun the script, and rebuild everything above this crate,
//! on every build. So only inputs that exist are named, with the message
//! folder itself (a new message file changes the folder).

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it")).join("ros-msgs");
    println!("cargo:rerun-if-changed={}", root.display());
    let (source, inputs) = roslibrust_codegen::find_and_generate_ros_messages_without_ros_package_path(vec![root]).expect("the vendored ROS messages parse");
    for input in inputs.iter().filter(|input| input.exists()) {
        println!("cargo:rerun-if-changed={}", input.display());
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it")).join("ros_msgs.rs");
    std::fs::write(out, source.to_string()).expect("OUT_DIR is writable");
}
