//! ROS time stamps: the wall clock, as the robot's nodes share it (the
//! agent runs on the robot).

use roslibrust::codegen::integral_types::Time;

/// Now, as a ROS stamp.
pub fn now_stamp() -> Time {
    let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    Time { secs: i32::try_from(since.as_secs()).unwrap_or(i32::MAX), nsecs: since.subsec_nanos() as i32 }
}

/// A stamp in seconds since the epoch.
pub fn ros_time_to_secs(t: &Time) -> f64 {
    f64::from(t.secs) + f64::from(t.nsecs) * 1e-9
}

/// A duration in seconds as a ROS duration.
pub fn duration(seconds: f64) -> roslibrust::codegen::integral_types::Duration {
    let seconds = seconds.max(0.0);
    let whole = seconds.floor();
    roslibrust::codegen::integral_types::Duration { sec: whole as i32, nsec: ((seconds - whole) * 1e9) as i32 }
}

/// A ROS duration in seconds.
pub fn duration_secs(d: &roslibrust::codegen::integral_types::Duration) -> f64 {
    f64::from(d.sec) + f64::from(d.nsec) * 1e-9
}
