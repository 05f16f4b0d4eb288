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
    let xs: Vec<f64> = items.iter().map(|p| p.x).collect();
    let ys: Vec<f64> = items.iter().map(|p| p.y).collect();
    let mut row_of = vec![0u8; n];
    let rows = group(&ys, ALIGN_SHARE * d, &mut order, &mut row_of);
    let stacks = items.iter().map(|p| p.stack).max().unwrap_or(0).saturating_add(1);

    // Items sorted by (row, level, x): each (row, level) line is one run.
    let mut by_line: Vec<usize> = (0..n).collect();
    by_line.sort_unstable_by(|&a, &b| (row_of[a], items[a].stack).cmp(&(row_of[b], items[b].stack)).then(xs[a].total_cmp(&xs[b])));
    // Start and end (exclusive) in `by_line` of each (row, level) run.
    let mut lines: Vec<(u8, u8, usize, usize)> = Vec::new();
    for (k, &i) in by_line.iter().enumerate() {
        match lines.last_mut() {
            Some(line) if (line.0, line.1) == (row_of[i], items[i].stack) => line.3 = k + 1,
            _ => lines.push((row_of[i], items[i].stack, k, k + 1)),
        }
    }
    let line_of = |row: u8, stack: u8| lines.iter().find(|l| (l.0, l.1) == (row, stack)).map(|l| &by_line[l.2..l.3]);

    // Column gaps: consecutive items of a line (rows are straight lines in
    // every layout). Items closer than the alignment tolerance are one
    // column (a sloppy placement), not neighbours.
    let mut column_gaps = Vec::new();
    for &(_, _, start, end) in &lines {
        let line = &by_line[start..end];
        let mut prev: Option<usize> = None;
        for &i in line {
            if let Some(p) = prev {
                if xs[i] - xs[p] > ALIGN_SHARE * w {
                    let gap = xs[i] - xs[p] - w;
                    if gap <= MISSING_ITEM_SHARE * w {
                        column_gaps.push(gap);
                    }
                    prev = Some(i);
                }
            } else {
                prev = Some(i);
            }
        }
    }
    let column_gap = classify(&column_gaps);
    let column_pitch = w + column_gap.map_or(0.0, |g| g.mean_m.max(0.0));

    // The nearest |dx| from x to a sorted line of items.
    let nearest_dx = |line: &[usize], x: f64| -> f64 {
        let k = line.partition_point(|&j| xs[j] < x);
        let mut best = f64::INFINITY;
        for &j in line[k.saturating_sub(1)..(k + 1).min(line.len())].iter() {
            best = best.min((xs[j] - x).abs());
        }
        best
    };

    // Off-grid: ground-level items of adjacent rows offset by about half a
    // column pitch from their nearest neighbour in the row in front.
    let mut offsets_half = 0usize;
    let mut offsets_aligned = 0usize;
    for &(row, stack, start, end) in &lines {
        if row == 0 || stack != 0 {
            continue;
        }
        let Some(front) = line_of(row - 1, 0) else { continue };
        for &i in &by_line[start..end] {
            let ratio = nearest_dx(front, xs[i]) / column_pitch;
            if (0.3..=0.7).contains(&ratio) {
                offsets_half += 1;
            } else if ratio < 0.2 {
                offsets_aligned += 1;
            }
        }
    }
    let off_grid = offsets_half > offsets_aligned;

    // Fold shifted rows back onto the grid, then count columns. Rows are
    // shifted alternately; the direction comes from row 1 against row 0.
    let folded: Vec<f64> = if off_grid {
        let min_of = |r: u8| line_of(r, 0).and_then(|l| l.first()).map_or(f64::INFINITY, |&i| xs[i]);
        let sign = if min_of(1) >= min_of(0) { 1.0 } else { -1.0 };
        (0..n).map(|i| if row_of[i] % 2 == 1 { xs[i] - sign * column_pitch / 2.0 } else { xs[i] }).collect()
    } else {
        xs.clone()
    };
    let mut column_of = vec![0u8; n];
    let columns = group(&folded, ALIGN_SHARE * w, &mut order, &mut column_of);

    // Row gaps, each item against the line in front of it at its level:
    // straight ahead in a grid, diagonal when nested.
    let mut row_gaps = Vec::new();
    for &(row, stack, start, end) in &lines {
        if row == 0 {
            continue;
        }
        let Some(front) = line_of(row - 1, stack) else { continue };
        for &j in &by_line[start..end] {
            if off_grid {
                let k = front.partition_point(|&i| xs[i] < xs[j]);
                for &i in front[k.saturating_sub(1)..(k + 1).min(front.len())].iter() {
                    let dist = ((xs[j] - xs[i]).powi(2) + (ys[j] - ys[i]).powi(2)).sqrt();
                    let gap = dist - w;
                    if gap <= MISSING_ITEM_SHARE * w && (xs[j] - xs[i]).abs() < column_pitch {
                        row_gaps.push(gap);
                    }
                }
            } else if let Some(&i) = front.iter().find(|&&i| column_of[i] == column_of[j]) {
                let gap = ys[j] - ys[i] - d;
                if gap <= MISSING_ITEM_SHARE * d {
                    row_gaps.push(gap);
                }
            }
        }
    }
    let row_gap = classify(&row_gaps);
    let overlapping = |g: &Option<GapObservation>| g.is_some_and(|g| g.mean_m < -TOUCH_THRESHOLD_M);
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
    }

    #[test]
    fn a_missing_item_between_two_is_not_spacing() {
        // Columns 0 and 2 of a touching row: the hole is an unfilled slot.
        let obs = estimate(&can(), &[Placement { x: 0.0375, y: 0.0375, theta: 0.0, stack: 0 }, Placement { x: 0.1875, y: 0.0375, theta: 0.0, stack: 0 }]);
        assert_eq!(obs.columns, 2);
        assert_eq!(obs.column_gap, None);
    }

    #[test]
    fn nothing_placed_shows_nothing() {
        assert_eq!(estimate(&can(), &[]), Observation::default());
    }
}
