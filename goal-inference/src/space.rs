//! The hypothesis space of goal inference.
//!
//! The paper's τ = (n, m, s, dⁿ, dᵐ) with m ∈ 1..=7, n ∈ {1, fill} (its
//! n = 2: "as many rows as the shelf holds"), s ∈ 1..=5, and binary gaps that
//! exist only where there are at least two rows (dⁿ) or columns (dᵐ). Our
//! extension adds the row layout (grid or off-grid), which exists only with
//! several rows; the paper's evaluation runs without it.
//!
//! Hypotheses are enumerated in lexicographic order of (n, m, s, dⁿ, dᵐ,
//! layout), smaller values first, so an index comparison is the paper's tie
//! break ("configurations with smaller parameter values rank higher").

use protocol::arrangement::{MAX_COLUMNS, MAX_STACKS};
use protocol::Layout;

pub use protocol::teach::{GapClass, RowClass};

/// One candidate goal arrangement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Hypothesis {
    pub rows: RowClass,
    pub columns: u8,
    pub stacks: u8,
    /// `None` with one row.
    pub row_gap: Option<GapClass>,
    /// `None` with one column.
    pub column_gap: Option<GapClass>,
    /// `None` with one row (a single row has no layout).
    pub layout: Option<Layout>,
}

impl Hypothesis {
    /// One arrangement this hypothesis stands for: `fill_rows` rows when
    /// its rows fill the depth (else one), spaced gaps of `spaced_gap_m`
    /// (touching ones of 0), its layout (grid when it has none).
    pub fn example(&self, fill_rows: u8, spaced_gap_m: f64) -> protocol::Arrangement {
        let gap = |g: Option<GapClass>| protocol::Gap(if g == Some(GapClass::Spaced) { spaced_gap_m as f32 } else { 0.0 });
        protocol::Arrangement {
            rows: protocol::Rows::Count(if self.rows == RowClass::Fill { fill_rows } else { 1 }),
            columns: self.columns,
            stacks: self.stacks,
            row_gap: gap(self.row_gap),
            column_gap: gap(self.column_gap),
            layout: self.layout.unwrap_or(Layout::Grid),
            ..protocol::Arrangement::default()
        }
    }
}

/// Every hypothesis, in tie-break order.
#[derive(Debug, Clone)]
pub struct HypothesisSpace {
    hypotheses: Vec<Hypothesis>,
    with_layout: bool,
}

impl HypothesisSpace {
    /// The paper's space (195 hypotheses), or ours with the row layout
    /// (325 hypotheses).
    pub fn new(with_layout: bool) -> Self {
        let mut hypotheses = Vec::new();
        for rows in [RowClass::One, RowClass::Fill] {
            for columns in 1..=MAX_COLUMNS {
                for stacks in 1..=MAX_STACKS {
                    let row_gaps: &[Option<GapClass>] = match rows {
                        RowClass::One => &[None],
                        RowClass::Fill => &[Some(GapClass::Touching), Some(GapClass::Spaced)],
                    };
                    let column_gaps: &[Option<GapClass>] = if columns == 1 { &[None] } else { &[Some(GapClass::Touching), Some(GapClass::Spaced)] };
                    let layouts: &[Option<Layout>] = match (rows, with_layout) {
                        (RowClass::Fill, true) => &[Some(Layout::Grid), Some(Layout::OffGrid)],
                        (RowClass::Fill, false) => &[Some(Layout::Grid)],
                        (RowClass::One, _) => &[None],
                    };
                    for &row_gap in row_gaps {
                        for &column_gap in column_gaps {
                            for &layout in layouts {
                                hypotheses.push(Hypothesis { rows, columns, stacks, row_gap, column_gap, layout });
                            }
                        }
                    }
                }
            }
        }
        HypothesisSpace { hypotheses, with_layout }
    }

    pub fn len(&self) -> usize {
        self.hypotheses.len()
    }

    pub fn is_empty(&self) -> bool {
        self.hypotheses.is_empty()
    }

    pub fn with_layout(&self) -> bool {
        self.with_layout
    }

    pub fn hypotheses(&self) -> &[Hypothesis] {
        &self.hypotheses
    }

    pub fn get(&self, index: usize) -> Hypothesis {
        self.hypotheses[index]
    }

    /// The hypothesis a goal arrangement falls in: an exact count of two or
    /// more rows counts as "fill" (the paper's n = 2), gaps become touching
    /// or spaced, interleaving (outside the space) counts as a grid. `None`
    /// only for an arrangement outside the bounds.
    pub fn classify(&self, goal: &protocol::Arrangement) -> Option<usize> {
        let rows = match goal.rows {
            protocol::Rows::Count(1) => RowClass::One,
            _ => RowClass::Fill,
        };
        let gap = |g: protocol::Gap| if g.is_touching() { GapClass::Touching } else { GapClass::Spaced };
        let h = Hypothesis {
            rows,
            columns: goal.columns,
            stacks: goal.stacks,
            row_gap: (rows == RowClass::Fill).then(|| gap(goal.row_gap)),
            column_gap: (goal.columns > 1).then(|| gap(goal.column_gap)),
            layout: match (rows, self.with_layout, goal.layout) {
                (RowClass::One, _, _) => None,
                (RowClass::Fill, true, Layout::OffGrid) => Some(Layout::OffGrid),
                (RowClass::Fill, _, _) => Some(Layout::Grid),
            },
        };
        self.index_of(&h)
    }

    /// The index of `h`, if it is in the space.
    pub fn index_of(&self, h: &Hypothesis) -> Option<usize> {
        self.hypotheses.iter().position(|x| x == h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn space_sizes_and_order() {
        let paper = HypothesisSpace::new(false);
        // n=1: 5 + 6·5·2 = 65; fill: 5·2 + 6·5·2·2 = 130.
        assert_eq!(paper.len(), 195);
        assert_eq!(HypothesisSpace::new(true).len(), 325);
        let h = paper.hypotheses();
        assert_eq!(h[0], Hypothesis { rows: RowClass::One, columns: 1, stacks: 1, row_gap: None, column_gap: None, layout: None });
        assert!(h.windows(2).all(|w| (w[0].rows, w[0].columns, w[0].stacks) <= (w[1].rows, w[1].columns, w[1].stacks)));
    }
}
