//! The robot through ROS, in a test binary of its own: it runs its ROS
//! master, simulated Fetch and agent without other tests loading the
//! machine beside it (under the full suite's load its device timeouts
//! fired).

mod ros;
mod support;
