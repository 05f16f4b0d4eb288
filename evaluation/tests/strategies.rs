//! The paper's statements about the teaching strategies (Sec. IV-B),
//! checked on the strategy evaluation.

use evaluation::strategies::{EvalConfig, Strategy as Teaching, Teacher};
use goal_inference::prior::PriorParams;
use goal_inference::*;
use proptest::prelude::*;
use protocol::Layout;

fn prior_params() -> impl Strategy<Value = PriorParams> {
    (0.05f64..0.95, 0.001f64..0.2, 0.0001f64..0.05, 0.0001f64..0.05, 0.001f64..0.1)
        .prop_map(|(fill_rows, zero_cell, row_spaced, column_spaced, off_grid)| PriorParams { fill_rows, zero_cell, row_spaced, column_spaced, off_grid })
}

/// The paper's n in the bound n + m + s − 2: 1 row, or 2 for "fill".
fn paper_n(h: &Hypothesis) -> u32 {
    if h.rows == RowClass::Fill {
        2
    } else {
        1
    }
}

#[test]
fn every_arrangement_obeys_the_strategy_bounds_under_the_table_i_prior() {
    let space = HypothesisSpace::new(false);
    let prior = Prior::table_i(&space, PriorParams::default());
    let teacher = Teacher::new(&space, &prior, EvalConfig::default());
    for (i, h) in space.hypotheses().iter().enumerate() {
        let od = teacher.run(Teaching::Od, false, i);
        assert!(od.placements <= paper_n(h) + u32::from(h.columns) + u32::from(h.stacks) - 2, "{h:?}: {od:?}");
        for s in [Teaching::Ns, Teaching::Pas] {
            assert!(teacher.run(s, false, i).steps <= 5, "{s:?} on {h:?}");
        }
        for s in Teaching::ALL {
            assert!(teacher.run(s, true, i).steps <= teacher.run(s, false, i).steps, "{s:?}+select worse on {h:?}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn optimal_demonstration_never_needs_more_than_n_plus_m_plus_s_minus_2_placements(params in prior_params(), pick in 0usize..195) {
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, params);
        let teacher = Teacher::new(&space, &prior, EvalConfig::default());
        let h = space.get(pick);
        for select in [false, true] {
            let od = teacher.run(Teaching::Od, select, pick);
            prop_assert!(od.placements <= paper_n(&h) + u32::from(h.columns) + u32::from(h.stacks) - 2, "{:?}: {:?}", h, od);
        }
    }

    #[test]
    fn specification_strategies_never_need_more_than_5_steps(params in prior_params(), pick in 0usize..195) {
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, params);
        let teacher = Teacher::new(&space, &prior, EvalConfig::default());
        for s in [Teaching::Ns, Teaching::Pas] {
            for select in [false, true] {
                prop_assert!(teacher.run(s, select, pick).steps <= 5);
            }
        }
    }

    #[test]
    fn select_variants_are_never_worse(params in prior_params(), pick in 0usize..195) {
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, params);
        let teacher = Teacher::new(&space, &prior, EvalConfig::default());
        for s in Teaching::ALL {
            prop_assert!(teacher.run(s, true, pick).steps <= teacher.run(s, false, pick).steps);
        }
    }

}

/// What a fleet prior buys: programs taught in a store whose habits differ
/// from Table I (one-row spaced facings of 3 columns, and 2 columns stacked
/// 4 high) get cheaper to teach as the prior learns from each confirmed
/// program: from 2–3 actions to a single selection.
#[test]
fn teaching_gets_cheaper_as_the_fleet_prior_learns_a_stores_habits() {
    let space = HypothesisSpace::new(false);
    let table_i = Prior::table_i(&space, PriorParams::default());
    let habits = [
        Hypothesis { rows: RowClass::One, columns: 3, stacks: 1, row_gap: None, column_gap: Some(GapClass::Spaced), layout: None },
        Hypothesis {
            rows: RowClass::Fill,
            columns: 2,
            stacks: 4,
            row_gap: Some(GapClass::Touching),
            column_gap: Some(GapClass::Touching),
            layout: Some(Layout::Grid),
        },
    ];
    let habit_index: Vec<usize> = habits.iter().map(|h| space.index_of(h).unwrap()).collect();
    let mut counts = vec![0u32; space.len()];
    let mut steps = Vec::new();
    for k in 0..100 {
        let prior = Prior::learned(&table_i, &counts, 200.0).unwrap();
        let teacher = Teacher::new(&space, &prior, EvalConfig::default());
        let truth = habit_index[k % habits.len()];
        steps.push(teacher.run(Teaching::Pas, true, truth).steps);
        counts[truth] += 1; // the confirmed program is learned
    }
    // With the fleet's default strength α = 200, the store's habits reach
    // the top 4 suggestions after a few dozen confirmed programs.
    let mean = |s: &[u32]| f64::from(s.iter().sum::<u32>()) / s.len() as f64;
    let (first, last) = (mean(&steps[..10]), mean(&steps[70..]));
    assert!(first >= 2.0, "{steps:?}");
    assert!(last <= 1.0, "late programs should need one step (a selection): {steps:?}");
}
