//! The robot through ROS: a real ROS master (`roscore` on a free loopback
//! port), the simulated Fetch served as a ROS node, the standard ROS tools
//! looking at it, and an agent whose executor holds only the ROS drivers
//! completing a coordinator's job. Skipped loudly without the `ros`
//! feature or without `roscore` on PATH; with `CI` set, failing instead.

/// Skips (or, under CI, fails) a ROS test.
fn skip(why: &str) {
    if std::env::var_os("CI").is_some() {
        panic!("ROS test cannot run under CI: {why}");
    }
    eprintln!("SKIPPED (ROS): {why}");
}

#[cfg(not(feature = "ros"))]
#[test]
fn the_robot_through_ros() {
    skip("built without the `ros` feature (cargo test --features fleet-tests/ros)");
}

#[cfg(feature = "ros")]
mod with_ros;
