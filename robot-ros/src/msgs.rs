//! The Rust types of the vendored ROS 1 messages (`ros-msgs/`), generated
//! by `build.rs`.
#![allow(clippy::all, missing_docs, non_snake_case, non_camel_case_types, unused)]

include!(concat!(env!("OUT_DIR"), "/ros_msgs.rs"));
