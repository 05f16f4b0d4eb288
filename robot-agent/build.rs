//! Generates the Rust types of the vendored ROS 1 messages (`ros-msgs/`)
//! when the `ros` feature is on.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "ros")]
    {
        let root = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it")).join("ros-msgs");
        let (source, inputs) =
            roslibrust_codegen::find_and_generate_ros_messages_without_ros_package_path(vec![root]).expect("the vendored ROS messages parse");
        for input in inputs {
            println!("cargo:rerun-if-changed={}", input.display());
        }
        let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it")).join("ros_msgs.rs");
        std::fs::write(out, source.to_string()).expect("OUT_DIR is writable");
    }
}
