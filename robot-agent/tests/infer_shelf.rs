//! Teaching from a stocked shelf (paper Sec. III-F): on every Table II
//! task, perceived with the realistic sensor in the cluttered store, a full
//! shelf's top suggestion is the task's arrangement, and a half-stocked
//! one's four suggestions include it. The half is the corner a teacher sets
//! up (growing along rows, columns and stacks at once): the front half of a
//! two-row shelf cannot show its row gap to anyone.
//!
//! One limit is stated, not hidden: half of a one-row task (two items side
//! by side, of three or four) is the same evidence as the whole of smaller
//! arrangements, and Table I ranks those first; no count-based inference
//! can lift the true one above them. For those tasks the test requires the
//! truth to stay possible and within the 16 most likely (measured: 7th for
//! 1 × 3, 14th for 1 × 4).
#![cfg(feature = "sim")]

use std::sync::Arc;

use goal_inference::{HypothesisSpace, Prior, PriorParams};
use robot_agent::evaluation::perception_bench::task_frame_of;
use robot_agent::evaluation::tasks::{table_ii, task_shelf};
use robot_agent::perception::{perceive, CloudFrame, PerceptionConfig};
use robot_agent::shelf_inference::{infer_shelf, Stocking};
use robot_agent::sim::scene::teaching_corner;
use robot_agent::sim::sensor::SensorModel;

#[test]
fn a_stocked_shelf_teaches_its_own_arrangement() {
    let space = Arc::new(HypothesisSpace::new(true));
    let prior = Arc::new(Prior::table_i(&space, PriorParams::default()));
    let mut report = Vec::new();
    for task in table_ii() {
        let truth = space.classify(&task.goal).expect("Table II is in the space");
        let slots = task.goal.slots(&task.product, &task_shelf()).unwrap();
        let total = slots.len();
        for (count, stocking, within) in [(total, Stocking::Full, 1), (total.div_ceil(2), Stocking::Partial, 4)] {
            let stocked = teaching_corner(&slots, count);
            let (_, frame) = task_frame_of(&task, &stocked, 40 + u64::from(task.id), SensorModel::Realistic);
            let seen = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&task.product), &PerceptionConfig::default()).unwrap();
            let (session, inferred) = infer_shelf(&seen, &task.product, space.clone(), prior.clone(), 0.35, stocking).unwrap();
            assert_eq!(inferred.demonstrations.len(), count, "task {}: {count} items perceived as {:?}", task.id, inferred.demonstrations);
            let rank = inferred.ranked.iter().position(|&i| i == truth);
            report.push(format!(
                "task {} with {count} of {total}: rank {rank:?} (overall {:?}; τ_M {:?}; suggestions {:?})",
                task.id,
                session.ranking().rank_of(truth),
                inferred.view.observation,
                inferred.view.suggestions.iter().map(|s| s.arrangement.to_string()).collect::<Vec<_>>()
            ));
            let one_row_half = stocking == Stocking::Partial && task.goal.rows == protocol::Rows::Count(1);
            let overall = session.ranking().rank_of(truth);
            if one_row_half && overall.is_none_or(|r| r > 16) {
                report.push(format!("FAIL: the one-row arrangement {} must stay within the 16 most likely", task.goal));
            } else if !one_row_half && rank.is_none_or(|r| r >= within) {
                report.push(format!("FAIL: the task's arrangement {} must be within the top {within}", task.goal));
            }
        }
    }
    println!("{}", report.join("\n"));
    assert!(!report.iter().any(|l| l.starts_with("FAIL")));
}
