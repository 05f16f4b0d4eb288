//! Teaching from a stocked shelf (paper Sec. III-F): on every Table II
//! task, perceived with the realistic sensor in the cluttered store, a full
//! shelf's top suggestion is the task's arrangement. Two half-stocked
//! shelves are tried on every task:
//!
//! - the shelf shoppers leave, every other column taken whole: the items
//!   left stand apart, and τ_M spans the empty slots between them;
//! - the corner a teacher sets up (growing along rows, columns and stacks at
//!   once): the front half of a two-row shelf cannot show its row gap to
//!   anyone.
//!
//! Where the items left show the arrangement's extent (its first and last
//! column and row and its top level are stocked), the four suggestions
//! must include it; the corner halves of the multi-row tasks must too.
//! Where they do not, the test says so rather than hiding it: the items
//! left are then the whole of a smaller arrangement, or one column that
//! shows neither the column count nor the gap, Table I ranks the smaller
//! ones first, and no count-based inference can lift the true one above
//! them. Those cases must keep the truth possible and within the 32 most
//! likely, and their ranks are printed (measured: 6th to 29th).

use std::sync::Arc;

use evaluation::perception_bench::task_frame_of;
use evaluation::tasks::{table_ii, task_shelf};
use goal_inference::{HypothesisSpace, Prior, PriorParams};
use robot_agent::perception::{perceive, CloudFrame, PerceptionConfig};
use robot_agent::shelf_inference::{infer_shelf, Stocking};
use robot_sim::scene::{every_other_column, teaching_corner};
use robot_sim::sensor::SensorModel;

#[test]
fn a_stocked_shelf_teaches_its_own_arrangement() {
    let space = Arc::new(HypothesisSpace::new(true));
    let prior = Arc::new(Prior::table_i(&space, PriorParams::default()));
    let mut report = Vec::new();
    for task in table_ii() {
        let truth = space.classify(&task.goal).expect("Table II is in the space");
        let slots = task.goal.slots(&task.product, &task_shelf()).unwrap();
        let total = slots.len();
        let halves = [
            ("full", slots.clone(), Stocking::Full, 1),
            ("shoppers' half", every_other_column(&slots), Stocking::Partial, 4),
            ("corner half", teaching_corner(&slots, total.div_ceil(2)), Stocking::Partial, 4),
        ];
        // A one-column shelf has no other column to take (task 1): its
        // halves are the corner's.
        for (pattern, stocked, stocking, within) in halves.into_iter().filter(|h| h.2 == Stocking::Full || h.1.len() < total) {
            let count = stocked.len();
            let (_, frame) = task_frame_of(&task, &stocked, 40 + u64::from(task.id), SensorModel::Realistic);
            let seen = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&task.product), &PerceptionConfig::default()).unwrap();
            let (session, inferred) = infer_shelf(&seen, &task.product, space.clone(), prior.clone(), 0.35, stocking).unwrap();
            assert_eq!(inferred.demonstrations.len(), count, "task {}: {count} items perceived as {:?}", task.id, inferred.demonstrations);
            let rank = inferred.ranked.iter().position(|&i| i == truth);
            report.push(format!(
                "task {} {pattern}, {count} of {total}: rank {rank:?} (overall {:?}; τ_M {:?}; suggestions {:?})",
                task.id,
                session.ranking().rank_of(truth),
                inferred.view.observation,
                inferred.view.suggestions.iter().map(|s| s.arrangement.to_string()).collect::<Vec<_>>()
            ));
            let multi_row_corner = pattern == "corner half" && task.goal.rows != protocol::Rows::Count(1);
            let required = stocking == Stocking::Full || shows_extent(&slots, &stocked) || multi_row_corner;
            let overall = session.ranking().rank_of(truth);
            if !required && overall.is_none_or(|r| r > 32) {
                report.push(format!("FAIL: {} must stay within the 32 most likely", task.goal));
            } else if required && rank.is_none_or(|r| r >= within) {
                report.push(format!("FAIL: the task's arrangement {} must be within the top {within}", task.goal));
            } else if !required {
                report.push(format!("  (the items left do not show the extent of {}: rank {overall:?} is reported, not required)", task.goal));
            }
        }
    }
    println!("{}", report.join("\n"));
    assert!(!report.iter().any(|l| l.starts_with("FAIL")));
}

/// Whether the stocked slots show the arrangement's extent: its first and
/// last column, its first and last row and its top level each hold an item.
fn shows_extent(all: &[protocol::arrangement::Slot], stocked: &[protocol::arrangement::Slot]) -> bool {
    let span = |slots: &[protocol::arrangement::Slot], f: fn(&protocol::arrangement::Slot) -> u8| {
        (slots.iter().map(f).min().unwrap_or(0), slots.iter().map(f).max().unwrap_or(0))
    };
    [|s: &protocol::arrangement::Slot| s.column, |s: &protocol::arrangement::Slot| s.row, |s: &protocol::arrangement::Slot| s.stack]
        .into_iter()
        .all(|f| span(all, f) == span(stocked, f))
}
