//! Property tests for the paper's statements about goal inference
//! (Sec. III-C): the ground truth is never ruled out; goals classify.

use std::sync::Arc;

use goal_inference::prior::PriorParams;
use goal_inference::*;
use proptest::prelude::*;
use protocol::{Arrangement, Gap, Layout, Product, Rows, Shape, ShelfGeometry};

fn prior_params() -> impl Strategy<Value = PriorParams> {
    (0.05f64..0.95, 0.001f64..0.2, 0.0001f64..0.05, 0.0001f64..0.05, 0.001f64..0.1)
        .prop_map(|(fill_rows, zero_cell, row_spaced, column_spaced, off_grid)| PriorParams { fill_rows, zero_cell, row_spaced, column_spaced, off_grid })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    /// Any partial demonstration of the ground truth (objects resting on
    /// what is below them, a few millimetres of noise) plus any true
    /// specifications leaves the ground truth possible.
    #[test]
    fn the_ground_truth_is_never_given_zero_probability(
        pick in 0usize..325,
        params in prior_params(),
        size in 0.05f64..0.12,
        spaced in 0.015f64..0.025,
        rows_filled in 2u8..4,
        keep in prop::collection::vec(any::<bool>(), 420),
        noise in prop::collection::vec(-0.002f64..0.002, 840),
        specs in prop::collection::vec(any::<bool>(), 6),
        prefix_len in 0usize..60,
    ) {
        let space = Arc::new(HypothesisSpace::new(true));
        let prior = Arc::new(Prior::table_i(&space, params));
        let truth = space.get(pick);
        let off_grid = truth.layout == Some(Layout::OffGrid);
        let product = if off_grid || pick % 2 == 0 {
            Product::new("can", Shape::Cylinder, size, size, 0.1).unwrap()
        } else {
            Product::new("box", Shape::Box, size, size * 0.8, 0.1).unwrap()
        };
        let goal = truth.example(rows_filled, spaced);
        let shelf = ShelfGeometry { width_m: 2.0, depth_m: 1.0, clearance_m: 1.0 };
        let mut slots = goal.slots(&product, &shelf).unwrap();
        // Demonstration order: front row first, bottom level first.
        slots.sort_by_key(|s| (s.stack, s.row, s.column));
        let chosen: Vec<_> = if off_grid {
            // Nested rows are demonstrated as a progression.
            slots.iter().take(prefix_len).copied().collect()
        } else {
            let mut chosen: Vec<protocol::Slot> = Vec::new();
            for (k, s) in slots.iter().enumerate() {
                let supported = s.stack == 0 || chosen.iter().any(|c| (c.row, c.column, c.stack + 1) == (s.row, s.column, s.stack));
                if keep[k] && supported {
                    chosen.push(*s);
                }
            }
            chosen
        };
        let mut session = TeachingSession::new(space.clone(), prior, product, shelf).unwrap();
        for (k, s) in chosen.iter().enumerate() {
            let p = Placement { x: s.x + noise[2 * k], y: s.y + noise[2 * k + 1], theta: 0.0, stack: s.stack };
            prop_assert!(session.demonstrate(p).is_ok(), "placement {:?} refused for {:?}", p, truth);
        }
        let true_specs = [
            (Parameter::Rows, Some(Value::Rows(truth.rows))),
            (Parameter::Columns, Some(Value::Count(truth.columns))),
            (Parameter::Stacks, Some(Value::Count(truth.stacks))),
            (Parameter::RowGap, truth.row_gap.map(Value::Gap)),
            (Parameter::ColumnGap, truth.column_gap.map(Value::Gap)),
            (Parameter::Layout, truth.layout.map(Value::Layout)),
        ];
        for ((param, value), on) in true_specs.into_iter().zip(specs) {
            if let (Some(value), true) = (value, on) {
                prop_assert!(session.specify(param, value).is_ok(), "{:?}={:?} refused for {:?}", param, value, truth);
            }
        }
        let p = session.ranking().posterior()[pick];
        prop_assert!(p > 0.0, "ground truth {:?} ruled out by {:?}", truth, session.view().observation);
    }
}
#[test]
fn goals_classify_into_their_hypothesis() {
    let space = HypothesisSpace::new(true);
    let goal = Arrangement { rows: Rows::Count(3), columns: 3, stacks: 1, layout: Layout::OffGrid, column_gap: Gap(0.02), ..Arrangement::default() };
    let h = space.get(space.classify(&goal).unwrap());
    assert_eq!(
        h,
        Hypothesis {
            rows: RowClass::Fill,
            columns: 3,
            stacks: 1,
            row_gap: Some(GapClass::Touching),
            column_gap: Some(GapClass::Spaced),
            layout: Some(Layout::OffGrid)
        }
    );
    let single = Arrangement { rows: Rows::Count(1), ..Arrangement::default() };
    assert_eq!(space.get(space.classify(&single).unwrap()).rows, RowClass::One);
}
