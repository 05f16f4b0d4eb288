//! Table II through the product's path: a run is a job that a coordinator
//! dispatches to a robot agent over loopback Zenoh, the runtime and
//! executor a robot runs; it gives what the direct loop gives.

use evaluation::tasks_bench::{run, BenchDriver, BenchPath};
use robot_sim::sensor::SensorModel;
use robot_sim::Fidelity;

#[test]
fn a_table_ii_task_runs_as_a_fleet_job_and_matches_the_direct_loop() {
    let fleet = run(1, 3, Some(2), SensorModel::Realistic, &BenchDriver::InProcess, Fidelity::Kinematic, BenchPath::Fleet).unwrap();
    assert_eq!(fleet.path, BenchPath::Fleet);
    let task = &fleet.tasks[0];
    assert_eq!((task.runs, task.successes), (1, 1), "{task:?}");
    assert_eq!(task.placed, task.objects, "{task:?}");
    assert_eq!(task.verified, task.placed, "every placed item verified by the job's final look: {task:?}");
    let direct = run(1, 3, Some(2), SensorModel::Realistic, &BenchDriver::InProcess, Fidelity::Kinematic, BenchPath::Direct).unwrap();
    assert_eq!(direct.path, BenchPath::Direct);
    // The same seed, the same loop: the same world at the end.
    assert_eq!(direct.tasks[0].max_position_error_m, task.max_position_error_m);
    assert_eq!(direct.tasks[0].mean_seconds_simulated, task.mean_seconds_simulated);
}
