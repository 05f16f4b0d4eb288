//! Table II over ROS (`bench-tasks --driver ros`): each run's simulated
//! Fetch is served as a ROS node on the given master, and the executor
//! drives it through the ROS drivers only; the served devices come back
//! at the end for the check.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use super::task_outcome::{FailureKind, RunFailure};
use robot_agent::devices::BaseDriver;
use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
use robot_ros::fetch_sim::{serve, FetchSimConfig};
use robot_ros::{names, RosConfig, RosFetch};
use robot_sim::SimulatedFetch;

/// The runtime the simulated Fetch nodes run on, shared by the runs.
fn runtime() -> &'static tokio::runtime::Runtime {
    static RUNTIME: OnceLock<tokio::runtime::Runtime> = OnceLock::new();
    RUNTIME.get_or_init(|| tokio::runtime::Builder::new_multi_thread().worker_threads(2).thread_name("fetch-sim").enable_all().build().expect("a runtime"))
}

/// Serves `body` as the Fetch on `master`, runs `work` on an executor over
/// the ROS drivers, and returns its result with the body.
pub fn over_ros<T>(
    master: &str,
    body: SimulatedFetch,
    config: FetchConfig,
    work: impl FnOnce(&mut FetchExecutor<RosFetch>) -> Result<T, RunFailure>,
) -> Result<(T, SimulatedFetch), RunFailure> {
    let device = |e: String| RunFailure::new(FailureKind::Device, e);
    static RUN: AtomicU64 = AtomicU64::new(0);
    let run = RUN.fetch_add(1, Ordering::Relaxed);
    let site = body.site().cloned().ok_or_else(|| device("the bench's Fetch stands at no site".into()))?;
    let sites = Arc::new(Mutex::new(std::iter::once((names::board_frame(&site), site)).collect()));
    let mut sim_config = FetchSimConfig::new(master);
    sim_config.node_name = format!("bench_fetch_sim_{}_{run}", std::process::id());
    sim_config.camera_hz = 10.0;
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let served = runtime().spawn(serve(sim_config, body, sites, async move {
        let _ = stopped.await;
    }));
    let outcome = RosFetch::connect(RosConfig::new(master, &format!("bench_agent_{}_{run}", std::process::id()))).map_err(|e| device(e.to_string())).and_then(
        |devices| {
            let mut executor = FetchExecutor::new(devices, config);
            work(&mut executor)
        },
    );
    let _ = stop.send(());
    // Waited for by handing over, not by blocking on the runtime: the
    // caller may itself be on a runtime's thread.
    let (tx, rx) = std::sync::mpsc::channel();
    runtime().spawn(async move {
        let _ = tx.send(served.await);
    });
    let body = rx.recv().map_err(|e| device(e.to_string()))?.map_err(|e| device(e.to_string()))?.map_err(|e| device(e.to_string()))?;
    Ok((outcome?, body))
}
