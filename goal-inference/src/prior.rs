//! The prior over arrangements, from Table I of the paper.
//!
//! Table I gives the joint share of columns (1..=7) and stacks (1..=4, >4)
//! over the 3,949 labelled shelf images; ">4" is our s = 5 (the bound). Cells
//! printed as 0.0% were below 0.05%; we give them 0.02% (`zero_cell`) so
//! that no arrangement inside the bounds is impossible a priori.
//!
//! The paper does not split rows: it coded every image as "as many rows as
//! possible". We choose P(fill) = 0.9, P(one row) = 0.1 (`fill_rows`): most
//! shelves are filled to depth, and single-row facings exist (front-only
//! displays). Gaps: "at least 0.26%" of arrangements were spaced in the row
//! or column direction; we split that share evenly, P(dⁿ spaced | several
//! rows) = P(dᵐ spaced | several columns) = 0.13%. Off-grid: 1.75% of
//! arrangements, P(off-grid | several rows) = 1.75%.
//!
//! The prior is a value ([`Prior`]): the fleet replaces it with one learned
//! from confirmed programs ([`Prior::from_weights`]).

use serde::{Deserialize, Serialize};

use super::space::{GapClass, Hypothesis, HypothesisSpace, RowClass};
use protocol::Layout;

/// Table I in percent: rows are columns 1..=7, entries stacks 1, 2, 3, 4, >4.
pub const TABLE_I: [[f64; 5]; 7] = [
    [49.4, 4.4, 0.7, 0.2, 2.3],
    [29.6, 3.4, 0.4, 0.0, 1.4],
    [5.8, 0.5, 0.0, 0.0, 0.0],
    [1.3, 0.2, 0.0, 0.0, 0.1],
    [0.1, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0],
];

/// The free parameters of the Table I prior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PriorParams {
    /// P(n = fill); P(n = 1) is the rest.
    pub fill_rows: f64,
    /// Percent given to Table I cells printed as 0.0%.
    pub zero_cell: f64,
    /// P(dⁿ spaced | n = fill).
    pub row_spaced: f64,
    /// P(dᵐ spaced | m > 1).
    pub column_spaced: f64,
    /// P(off-grid | n = fill), in a space with layouts.
    pub off_grid: f64,
}

impl Default for PriorParams {
    fn default() -> Self {
        PriorParams { fill_rows: 0.9, zero_cell: 0.02, row_spaced: 0.0013, column_spaced: 0.0013, off_grid: 0.0175 }
    }
}

/// A normalized probability per hypothesis of a [`HypothesisSpace`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prior {
    probabilities: Vec<f64>,
}

impl Prior {
    /// The Table I prior over `space`.
    pub fn table_i(space: &HypothesisSpace, params: PriorParams) -> Self {
        let weights = space.hypotheses().iter().map(|h| table_i_weight(h, &params, space.with_layout())).collect();
        Prior::from_weights(weights).expect("Table I weights are positive")
    }

    /// A prior from non-negative weights, one per hypothesis in space order
    /// (e.g. counts of confirmed programs plus pseudo-counts). Returns `None`
    /// if a weight is negative or not finite, or all are zero.
    pub fn from_weights(weights: Vec<f64>) -> Option<Self> {
        if weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
            return None;
        }
        let total: f64 = weights.iter().sum();
        if total <= 0.0 {
            return None;
        }
        Some(Prior { probabilities: weights.into_iter().map(|w| w / total).collect() })
    }

    pub fn probabilities(&self) -> &[f64] {
        &self.probabilities
    }

    pub fn len(&self) -> usize {
        self.probabilities.len()
    }

    pub fn is_empty(&self) -> bool {
        self.probabilities.is_empty()
    }
}

/// The hypothesis space the fleet prior is expressed in: ours, with the row
/// layout ([`HypothesisSpace::new`] with `true`).
pub const FLEET_SPACE: &str = "tau-layout/1";
/// Hypotheses in [`FLEET_SPACE`] (checked against the enumeration in a test).
pub const FLEET_SPACE_LEN: usize = 325;

impl Prior {
    /// The prior learned from confirmed programs: the posterior mean of a
    /// Dirichlet whose base measure is `base` with strength `alpha`,
    ///
    /// P(τ) = (α · P₀(τ) + c(τ)) / (α + N),
    ///
    /// where c(τ) counts confirmed programs whose goal falls in τ and N is
    /// their total. With α = 200 the fleet's own programs weigh as much as
    /// Table I once it has confirmed 200 of them; every hypothesis keeps a
    /// non-zero probability. `None` if `counts` does not match the space or
    /// `alpha` is not positive.
    pub fn learned(base: &Prior, counts: &[u32], alpha: f64) -> Option<Prior> {
        if counts.len() != base.len() || !(alpha.is_finite() && alpha > 0.0) {
            return None;
        }
        let weights = base.probabilities.iter().zip(counts).map(|(p, &c)| alpha * p + f64::from(c)).collect();
        Prior::from_weights(weights)
    }
}

fn table_i_weight(h: &Hypothesis, p: &PriorParams, with_layout: bool) -> f64 {
    let cell = TABLE_I[usize::from(h.columns - 1)][usize::from(h.stacks - 1)];
    let mut w = if cell > 0.0 { cell } else { p.zero_cell };
    w *= match h.rows {
        RowClass::Fill => p.fill_rows,
        RowClass::One => 1.0 - p.fill_rows,
    };
    let gap = |g: Option<GapClass>, spaced: f64| match g {
        None => 1.0,
        Some(GapClass::Touching) => 1.0 - spaced,
        Some(GapClass::Spaced) => spaced,
    };
    w *= gap(h.row_gap, p.row_spaced) * gap(h.column_gap, p.column_spaced);
    if with_layout {
        w *= match h.layout {
            None => 1.0,
            Some(Layout::Grid) => 1.0 - p.off_grid,
            Some(_) => p.off_grid,
        };
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_i_prior_is_normalized_and_positive() {
        for with_layout in [false, true] {
            let space = HypothesisSpace::new(with_layout);
            let prior = Prior::table_i(&space, PriorParams::default());
            let total: f64 = prior.probabilities().iter().sum();
            assert!((total - 1.0).abs() < 1e-12);
            assert!(prior.probabilities().iter().all(|p| *p > 0.0));
        }
        // Table I sums to 100%.
        let sum: f64 = TABLE_I.iter().flatten().sum();
        assert!((sum - 100.0).abs() < 0.5, "{sum}"); // printed percentages are rounded
    }

    #[test]
    fn most_likely_is_fill_one_column_one_stack_touching() {
        let space = HypothesisSpace::new(false);
        let prior = Prior::table_i(&space, PriorParams::default());
        let best = prior.probabilities().iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
        let h = space.get(best);
        assert_eq!((h.rows, h.columns, h.stacks, h.row_gap), (RowClass::Fill, 1, 1, Some(GapClass::Touching)));
    }

    #[test]
    fn fleet_space_length_matches_its_enumeration() {
        assert_eq!(HypothesisSpace::new(true).len(), FLEET_SPACE_LEN);
    }

    #[test]
    fn bad_weights_are_refused() {
        assert!(Prior::from_weights(vec![0.0, 0.0]).is_none());
        assert!(Prior::from_weights(vec![1.0, f64::NAN]).is_none());
        assert!(Prior::from_weights(vec![1.0, -1.0]).is_none());
    }
}
