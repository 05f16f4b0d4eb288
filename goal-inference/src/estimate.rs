//! τ_M from the objects placed so far (paper Sec. III-C).
//!
//! Rows and columns are alignment groups of the objects' y (depth) and x
//! (across) coordinates, with a tolerance of 40% of the product's depth or
//! width; stacks are the highest stack level plus one; gaps are measured
//! between neighbours and classed touching or not by majority, as the paper
//! does, and their mean is kept in metres (its Sec. III-F extension).
//! Off-grid rows (every other row shifted by half a column pitch) are
//! recognized and folded back before counting columns, and overlapping
//! neighbours (negative gaps) mark interleaved soft packs.

use protocol::{Layout, Product};

use super::space::GapClass;

pub use protocol::teach::{GapObservation, Observation, Placement};

/// Per-pair threshold between touching and spaced: above the protocol's
/// 5 mm touching tolerance to absorb perception noise of a few millimetres.
pub const TOUCH_THRESHOLD_M: f64 = 0.008;
/// Alignment tolerance as a share of the product's size.
const ALIGN_SHARE: f64 = 0.4;

/// Groups sorted values into runs whose consecutive members differ by at
/// most `tol`; writes each value's group index into `group_of` (by original
/// position) and returns the group count.
fn group(values: &[f64], tol: f64, order: &mut Vec<usize>, group_of: &mut [u8]) -> u8 {
    order.clear();
    order.extend(0..values.len());
    order.sort_unstable_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut groups = 0u8;
    let mut last = f64::NEG_INFINITY;
    for &i in order.iter() {
        if values[i] - last > tol {
            groups = groups.saturating_add(1);
        }
        last = values[i];
        group_of[i] = groups - 1;
    }
    groups
}

fn classify(gaps: &[f64]) -> Option<GapObservation> {
    if gaps.is_empty() {
        return None;
    }
    let touching = gaps.iter().filter(|g| g.abs() <= TOUCH_THRESHOLD_M).count();
    let class = if 2 * touching >= gaps.len() { GapClass::Touching } else { GapClass::Spaced };
    let mean_m = gaps.iter().sum::<f64>() / gaps.len() as f64;
    Some(GapObservation { class, mean_m, pairs: gaps.len().min(usize::from(u16::MAX)) as u16 })
}

/// A neighbour gap wider than this share of the product's size is an
/// unfilled slot between the two, not spacing: it tells nothing about dⁿ, dᵐ.
pub const MISSING_ITEM_SHARE: f64 = 0.6;

/// The placements sorted into lines: items by (row, level, x), each
/// (row, level) line one run.
struct Lines {
    xs: Vec<f64>,
    ys: Vec<f64>,
    row_of: Vec<u8>,
    by_line: Vec<usize>,
    /// (row, level, start, end) of each run in `by_line`.
    runs: Vec<(u8, u8, usize, usize)>,
}

impl Lines {
    fn new(items: &[Placement], row_of: Vec<u8>) -> Self {
        let xs: Vec<f64> = items.iter().map(|p| p.x).collect();
        let ys: Vec<f64> = items.iter().map(|p| p.y).collect();
        let mut by_line: Vec<usize> = (0..items.len()).collect();
        by_line.sort_unstable_by(|&a, &b| (row_of[a], items[a].stack).cmp(&(row_of[b], items[b].stack)).then(xs[a].total_cmp(&xs[b])));
        let mut runs: Vec<(u8, u8, usize, usize)> = Vec::new();
        for (k, &i) in by_line.iter().enumerate() {
            match runs.last_mut() {
                Some(line) if (line.0, line.1) == (row_of[i], items[i].stack) => line.3 = k + 1,
                _ => runs.push((row_of[i], items[i].stack, k, k + 1)),
            }
        }
        Lines { xs, ys, row_of, by_line, runs }
    }

    fn line_of(&self, row: u8, stack: u8) -> Option<&[usize]> {
        self.runs.iter().find(|l| (l.0, l.1) == (row, stack)).map(|l| &self.by_line[l.2..l.3])
    }

    /// Column gaps: consecutive items of a line (rows are straight lines in
    /// every layout). Items closer than the alignment tolerance are one
    /// column (a sloppy placement), not neighbours.
    fn column_gaps(&self, w: f64) -> Vec<f64> {
        let mut gaps = Vec::new();
        for &(_, _, start, end) in &self.runs {
            let mut prev: Option<usize> = None;
            for &i in &self.by_line[start..end] {
                match prev {
                    Some(p) if self.xs[i] - self.xs[p] > ALIGN_SHARE * w => {
                        let gap = self.xs[i] - self.xs[p] - w;
                        if gap <= MISSING_ITEM_SHARE * w {
                            gaps.push(gap);
                        }
                        prev = Some(i);
                    }
                    Some(_) => {}
                    None => prev = Some(i),
                }
            }
        }
        gaps
    }

    /// The nearest |dx| from x to a sorted line of items.
    fn nearest_dx(&self, line: &[usize], x: f64) -> f64 {
        let k = line.partition_point(|&j| self.xs[j] < x);
        line[k.saturating_sub(1)..(k + 1).min(line.len())].iter().fold(f64::INFINITY, |best, &j| best.min((self.xs[j] - x).abs()))
    }

    /// Off-grid: ground-level items of adjacent rows offset by about half a
    /// column pitch from their nearest neighbour in the row in front.
    fn off_grid(&self, column_pitch: f64) -> bool {
        let (mut half, mut aligned) = (0usize, 0usize);
        for &(row, stack, start, end) in &self.runs {
            if row == 0 || stack != 0 {
                continue;
            }
            let Some(front) = self.line_of(row - 1, 0) else { continue };
            for &i in &self.by_line[start..end] {
                let ratio = self.nearest_dx(front, self.xs[i]) / column_pitch;
                if (0.3..=0.7).contains(&ratio) {
                    half += 1;
                } else if ratio < 0.2 {
                    aligned += 1;
                }
            }
        }
        half > aligned
    }

    /// The x of every item with shifted rows folded back onto the grid.
    /// Rows are shifted alternately; the direction comes from row 1 against
    /// row 0.
    fn folded(&self, off_grid: bool, column_pitch: f64) -> Vec<f64> {
        if !off_grid {
            return self.xs.clone();
        }
        let min_of = |r: u8| self.line_of(r, 0).and_then(|l| l.first()).map_or(f64::INFINITY, |&i| self.xs[i]);
        let sign = if min_of(1) >= min_of(0) { 1.0 } else { -1.0 };
        (0..self.xs.len()).map(|i| if self.row_of[i] % 2 == 1 { self.xs[i] - sign * column_pitch / 2.0 } else { self.xs[i] }).collect()
    }

    /// Row gaps, each item against the line in front of it at its level:
    /// straight ahead in a grid, diagonal when nested.
    /// Gaps between each item and its neighbour in the row in front. Off
    /// grid, that neighbour is diagonal: nested cylinders measure the
    /// distance between centres (less a diameter), while interleaved soft
    /// packs, whose rows are staggered but not nested, measure the depth
    /// between rows (less a depth), as [`Arrangement::row_pitch`] lays them
    /// out.
    ///
    /// [`Arrangement::row_pitch`]: protocol::Arrangement
    fn row_gaps(&self, (w, d): (f64, f64), off_grid: bool, interleaved: bool, column_of: &[u8], column_pitch: f64) -> Vec<f64> {
        let mut gaps = Vec::new();
        for &(row, stack, start, end) in &self.runs {
            if row == 0 {
                continue;
            }
            let Some(front) = self.line_of(row - 1, stack) else { continue };
            for &j in &self.by_line[start..end] {
                if off_grid {
                    let k = front.partition_point(|&i| self.xs[i] < self.xs[j]);
                    for &i in front[k.saturating_sub(1)..(k + 1).min(front.len())].iter() {
                        let gap = if interleaved {
                            self.ys[j] - self.ys[i] - d
                        } else {
                            ((self.xs[j] - self.xs[i]).powi(2) + (self.ys[j] - self.ys[i]).powi(2)).sqrt() - w
                        };
                        if gap <= MISSING_ITEM_SHARE * w && (self.xs[j] - self.xs[i]).abs() < column_pitch {
                            gaps.push(gap);
                        }
                    }
                } else if let Some(&i) = front.iter().find(|&&i| column_of[i] == column_of[j]) {
                    let gap = self.ys[j] - self.ys[i] - d;
                    if gap <= MISSING_ITEM_SHARE * d {
                        gaps.push(gap);
                    }
                }
            }
        }
        gaps
    }
}

/// The mean x of each column group, left to right (groups are numbered in
/// order of x).
fn column_centres(xs: &[f64], column_of: &[u8], groups: u8) -> Vec<f64> {
    let mut sums = vec![(0.0, 0usize); usize::from(groups)];
    for (&x, &c) in xs.iter().zip(column_of) {
        let s = &mut sums[usize::from(c)];
        *s = (s.0 + x, s.1 + 1);
    }
    sums.into_iter().map(|(sum, count)| sum / count.max(1) as f64).collect()
}

/// The columns a set of column centres spans, counting empty slots between
/// them: a line with a hole (a shopper took an item, or the teacher left it
/// for later) still spans the hole, as τ_M is the smallest arrangement that
/// holds every item. Between neighbours `dx` apart lie `k` pitches: by the
/// measured pitch when touching or spaced neighbours showed it, else the
/// fewest that leave no hole (gap ≤ [`MISSING_ITEM_SHARE`] of a width).
/// Any arrangement that holds the items has at least that many, so τ_M
/// never rules the truth out; a wide step that would need overlapping
/// items to be a hole stays one step.
///
/// Also returns the gaps those holes imply, but only where the count is the
/// only one possible (one slot more would need overlapping items) and the
/// product cannot overlap (soft packs interleave): five spaced pitches can
/// also be six nearly touching ones, and then the gap is not known.
fn spanned_columns(centres: &[f64], w: f64, measured_pitch: Option<f64>, may_overlap: bool) -> (u8, Vec<f64>) {
    let mut columns = centres.len().min(1);
    let mut implied = Vec::new();
    for pair in centres.windows(2) {
        let dx = pair[1] - pair[0];
        let steps = match measured_pitch {
            Some(pitch) if pitch > 0.0 => (dx / pitch).round().max(1.0) as usize,
            _ => {
                let k = (dx / ((1.0 + MISSING_ITEM_SHARE) * w)).ceil().max(1.0) as usize;
                let gap_of = |k: usize| dx / k as f64 - w;
                if k > 1 && gap_of(k) >= -TOUCH_THRESHOLD_M {
                    if !may_overlap && gap_of(k + 1) < -TOUCH_THRESHOLD_M {
                        implied.push(gap_of(k));
                    }
                    k
                } else {
                    1
                }
            }
        };
        columns += steps;
    }
    (columns.min(usize::from(u8::MAX)) as u8, implied)
}

/// Estimates τ_M from `placements` of `product`. Non-finite coordinates
/// are the caller's to reject (the session does); they are skipped here.
///
/// Neighbour searches run on index lists sorted by (row, level, x), so the
/// cost is O(n log n) (70 objects in a few microseconds).
pub fn estimate(product: &Product, placements: &[Placement]) -> Observation {
    let items: Vec<Placement> = placements.iter().copied().filter(|p| p.x.is_finite() && p.y.is_finite()).collect();
    let n = items.len();
    if n == 0 {
        return Observation::default();
    }
    let (w, d) = (product.width_m, product.depth_m);
    let mut order = Vec::with_capacity(n);
    let ys: Vec<f64> = items.iter().map(|p| p.y).collect();
    let mut row_of = vec![0u8; n];
    let rows = group(&ys, ALIGN_SHARE * d, &mut order, &mut row_of);
    let stacks = items.iter().map(|p| p.stack).max().unwrap_or(0).saturating_add(1);
    let lines = Lines::new(&items, row_of);
    let column_gap = classify(&lines.column_gaps(w));
    let column_pitch = w + column_gap.map_or(0.0, |g| g.mean_m.max(0.0));
    let off_grid = lines.off_grid(column_pitch);
    let mut column_of = vec![0u8; n];
    let folded = lines.folded(off_grid, column_pitch);
    let groups = group(&folded, ALIGN_SHARE * w, &mut order, &mut column_of);
    let measured_pitch = column_gap.map(|_| column_pitch);
    let may_overlap = product.shape == protocol::Shape::SoftPack;
    let (columns, implied_gaps) = spanned_columns(&column_centres(&folded, &column_of, groups), w, measured_pitch, may_overlap);
    let column_gap = column_gap.or_else(|| classify(&implied_gaps));
    let overlapping = |g: &Option<GapObservation>| g.is_some_and(|g| g.mean_m < -TOUCH_THRESHOLD_M);
    let row_gap = classify(&lines.row_gaps((w, d), off_grid, overlapping(&column_gap), &column_of, column_pitch));
    let layout = if overlapping(&column_gap) || (!off_grid && overlapping(&row_gap)) {
        Some(Layout::Interleaved)
    } else if off_grid {
        Some(Layout::OffGrid)
    } else if row_gap.is_some() {
        Some(Layout::Grid)
    } else {
        None
    };
    Observation { objects: n.min(usize::from(u16::MAX)) as u16, rows, columns, stacks, row_gap, column_gap, layout }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::*;

    fn placements(goal: &Arrangement, product: &Product) -> Vec<Placement> {
        let shelf = ShelfGeometry { width_m: 1.2, depth_m: 0.45, clearance_m: 0.8 };
        goal.slots(product, &shelf).unwrap().iter().map(|s| Placement { x: s.x, y: s.y, theta: 0.0, stack: s.stack }).collect()
    }

    fn can() -> Product {
        Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap()
    }

    #[test]
    fn grid_counts_and_gaps() {
        let goal = Arrangement { rows: Rows::Count(3), columns: 4, stacks: 2, column_gap: Gap(0.03), ..Arrangement::default() };
        let obs = estimate(&can(), &placements(&goal, &can()));
        assert_eq!((obs.rows, obs.columns, obs.stacks, obs.objects), (3, 4, 2, 24));
        let cg = obs.column_gap.unwrap();
        assert_eq!(cg.class, GapClass::Spaced);
        assert!((cg.mean_m - 0.03).abs() < 1e-9);
        assert_eq!(obs.row_gap.unwrap().class, GapClass::Touching);
        assert_eq!(obs.layout, Some(Layout::Grid));
    }

    #[test]
    fn off_grid_cylinders_are_recognized_and_folded() {
        let goal = Arrangement { rows: Rows::Count(3), columns: 3, layout: Layout::OffGrid, ..Arrangement::default() };
        let obs = estimate(&can(), &placements(&goal, &can()));
        assert_eq!((obs.rows, obs.columns), (3, 3));
        assert_eq!(obs.layout, Some(Layout::OffGrid));
        let rg = obs.row_gap.unwrap();
        assert_eq!(rg.class, GapClass::Touching, "{rg:?}");
    }

    #[test]
    fn interleaved_soft_packs_show_negative_gaps() {
        let bag = Product::new("candy bag", Shape::SoftPack, 0.14, 0.05, 0.2).unwrap();
        let goal = Arrangement { rows: Rows::Count(2), columns: 3, column_gap: Gap(-0.03), layout: Layout::Interleaved, ..Arrangement::default() };
        let obs = estimate(&bag, &placements(&goal, &bag));
        assert_eq!(obs.layout, Some(Layout::Interleaved));
        assert!(obs.column_gap.unwrap().mean_m < -0.02);
        // Staggered rows that touch in depth: the row gap is the goal's 0,
        // not the distance to the diagonal neighbour.
        let rg = obs.row_gap.unwrap();
        assert_eq!(rg.class, GapClass::Touching, "{rg:?}");
    }

    #[test]
    fn a_missing_item_between_two_is_not_spacing() {
        // Columns 0 and 2 of a touching row: the hole is an unfilled slot.
        let obs = estimate(&can(), &[Placement { x: 0.0375, y: 0.0375, theta: 0.0, stack: 0 }, Placement { x: 0.1875, y: 0.0375, theta: 0.0, stack: 0 }]);
        // τ_M spans the hole: three touching columns, the middle one empty.
        assert_eq!(obs.columns, 3);
        let gap = obs.column_gap.unwrap();
        assert_eq!(gap.class, GapClass::Touching);
        assert!(gap.mean_m.abs() < 1e-9, "{gap:?}");
    }

    #[test]
    fn a_hole_in_a_spaced_row_counts_by_the_measured_pitch() {
        // Columns 0, 1 and 3 of a row spaced 3 cm: the pitch the neighbours
        // show puts two pitches between the last two.
        let goal = Arrangement { rows: Rows::Count(1), columns: 4, column_gap: Gap(0.03), ..Arrangement::default() };
        let mut items = placements(&goal, &can());
        items.remove(2);
        let obs = estimate(&can(), &items);
        assert_eq!((obs.columns, obs.objects), (4, 3));
        assert!((obs.column_gap.unwrap().mean_m - 0.03).abs() < 1e-9);
    }

    #[test]
    fn an_ambiguous_hole_counts_the_fewest_slots_and_no_gap() {
        // Columns 0 and 3 of touching cans: two touching slots between them,
        // or one with a half-width gap. τ_M takes the fewer (a lower bound
        // any arrangement holding them meets) and leaves the gap unknown.
        let obs = estimate(&can(), &[Placement { x: 0.0375, y: 0.0375, theta: 0.0, stack: 0 }, Placement { x: 0.2625, y: 0.0375, theta: 0.0, stack: 0 }]);
        assert_eq!(obs.columns, 3);
        assert_eq!(obs.column_gap, None);
    }

    #[test]
    fn five_spaced_pitches_that_could_be_six_touching_leave_the_gap_unknown() {
        // Columns 1 and 6 of 5 cm cans spaced 15 mm in different rows (the
        // case proptest found): 5 × 65 mm is also 6 × 54 mm.
        let can = Product::new("can", Shape::Cylinder, 0.05, 0.05, 0.1).unwrap();
        let obs = estimate(&can, &[Placement { x: 0.415, y: 0.025, theta: 0.0, stack: 0 }, Placement { x: 0.09, y: 0.09, theta: 0.0, stack: 0 }]);
        assert_eq!(obs.columns, 6);
        assert_eq!(obs.column_gap, None);
    }

    #[test]
    fn a_wide_step_that_no_hole_explains_is_one_column() {
        // 5 cm apart, too far for neighbours; a hole would need overlapping
        // cans, so this is a wide spacing, not a missing item.
        let obs = estimate(&can(), &[Placement { x: 0.0375, y: 0.0375, theta: 0.0, stack: 0 }, Placement { x: 0.1625, y: 0.0375, theta: 0.0, stack: 0 }]);
        assert_eq!(obs.columns, 2);
        assert_eq!(obs.column_gap, None);
    }

    #[test]
    fn nothing_placed_shows_nothing() {
        assert_eq!(estimate(&can(), &[]), Observation::default());
    }
}
