//! Splitting a merged cluster into products: discs for round products, a
//! footprint lattice per row for boxes and bags (touching, spaced and
//! interleaved alike).

use super::discs::disc_centres;
use super::height_map::{cell_bounds, HeightMap};

/// Initial centres of the objects in one cluster.
#[allow(clippy::too_many_arguments)]
pub(super) fn split_cluster(
    cells: &[usize],
    tops: &[usize],
    nu: usize,
    cell: f64,
    (fw, fd): (f64, f64),
    round: bool,
    footprint_cells: f64,
    estimate: usize,
    map: &HeightMap,
) -> Vec<(f64, f64)> {
    let centroid = |cs: &[usize]| {
        let n = cs.len() as f64;
        let (su, sw) = cs.iter().fold((0.0, 0.0), |(a, b), &c| (a + (c % nu) as f64, b + (c / nu) as f64));
        ((su / n) * cell + cell / 2.0, (sw / n) * cell + cell / 2.0)
    };
    // A lone disc's centroid is refined on its top afterwards; a lone box
    // takes the lattice below, which places it from its edges (the centroid
    // leans towards the front face the camera sees).
    if estimate == 1 && round {
        return vec![centroid(cells)];
    }
    if round {
        let seeds = disc_centres(if tops.len() * 2 > cells.len() { tops } else { cells }, nu, cell, fw.min(fd) / 2.0, estimate);
        if !seeds.is_empty() {
            return seeds;
        }
    }
    box_lattice(cells, nu, cell, (fw, fd), footprint_cells, map).unwrap_or_else(|| vec![centroid(cells)])
}

/// The front face's depth from `(near, points)` of its cells: the
/// point-weighted median, then the weighted mean of the cells within 3 mm
/// of it (a cell of one stray point weighs one point).
fn weighted_face(mut face: Vec<(f32, u32)>) -> Option<f64> {
    face.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: u64 = face.iter().map(|f| u64::from(f.1)).sum();
    let mut seen = 0u64;
    let median = face.iter().find(|f| {
        seen += u64::from(f.1);
        2 * seen >= total
    })?;
    let m = f64::from(median.0);
    let (sum, n) =
        face.iter().filter(|f| (f64::from(f.0) - m).abs() <= 0.003).fold((0.0, 0u64), |(s, n), f| (s + f64::from(f.0) * f64::from(f.1), n + u64::from(f.1)));
    (n > 0).then(|| sum / n as f64)
}

/// A lattice of footprints over a cluster's cells, row by row; `None` when
/// no lattice place is covered enough.
fn box_lattice(cells: &[usize], nu: usize, cell: f64, (fw, fd): (f64, f64), footprint_cells: f64, map: &HeightMap) -> Option<Vec<(f64, f64)>> {
    let (near, far) = (&map.near, &map.far);
    // A lattice of footprints, row by row. Each row has its own extent, so
    // staggered rows keep their offset. Lines (rows of cells, or columns
    // within a row) count only when well filled, so a stray cell or a
    // sliver of a front face does not widen an extent.
    let (umin, umax, wmin, wmax) = cell_bounds(cells, nu);
    let mut per_row = vec![0usize; wmax - wmin + 1];
    for &c in cells {
        per_row[c / nu - wmin] += 1;
    }
    let fullest = per_row.iter().copied().max().unwrap_or(0);
    // The depth extent from the points themselves: the median nearest
    // point of the first well-filled line (the front faces) and the median
    // farthest of the last.
    let filled = |w: &usize| per_row[*w - wmin] >= fullest.div_ceil(3);
    let median = |mut v: Vec<f32>| -> Option<f64> {
        v.retain(|x| x.is_finite());
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).map(|&x| f64::from(x))
    };
    let line_cells = |w: usize| cells.iter().copied().filter(move |&c| c / nu == w);
    // The back edge shows on fewer cells (the tops' back rims curve away
    // from the camera): a line a sixth full still marks it.
    let reached = |w: &usize| per_row[*w - wmin] >= fullest.div_ceil(6);
    let edges = (wmin..=wmax).find(filled).zip((wmin..=wmax).rev().find(reached)).and_then(|(first, last)| {
        // The front face from its points: the sensor's noise puts a few of
        // them in the line before the face's, which is then "filled" with
        // cells of one or two points; each cell's face weighs by its points.
        let face: Vec<(f32, u32)> =
            (first..=(first + 2).min(wmax)).flat_map(line_cells).filter(|&c| near[c].is_finite()).map(|c| (near[c], map.face_n[c])).collect();
        let front = weighted_face(face)?;
        let back = median(line_cells(last).map(|c| far[c]).collect())?;
        (back > front).then_some((front - wmin as f64 * cell, back - wmin as f64 * cell))
    });
    let mut centres: Vec<(f64, f64)> = Vec::new();
    for cw in line_lattice(&per_row, fullest, cell, fd, edges, true) {
        let cw = wmin as f64 * cell + cw;
        // The row's core (its middle half) has no cells of the next row.
        let half = fd / 4.0;
        let core = |w: usize| (w as f64 * cell + cell / 2.0 - cw).abs() <= half;
        let band_rows = (wmin..=wmax).filter(|&w| core(w)).count();
        let mut per_column = vec![0usize; umax - umin + 1];
        for &c in cells.iter().filter(|&&c| core(c / nu)) {
            per_column[c % nu - umin] += 1;
        }
        let full = band_rows.max(1);
        centres.extend(line_lattice(&per_column, full, cell, fw, None, false).into_iter().map(|cu| (umin as f64 * cell + cu, cw)));
    }
    let mut covered = vec![0usize; centres.len()];
    for &c in cells {
        let (u, w) = ((c % nu) as f64 * cell + cell / 2.0, (c / nu) as f64 * cell + cell / 2.0);
        for (k, (cu, cw)) in centres.iter().enumerate() {
            if (u - cu).abs() <= fw / 2.0 && (w - cw).abs() <= fd / 2.0 {
                covered[k] += 1;
            }
        }
    }
    let seeds: Vec<(f64, f64)> = centres.iter().zip(&covered).filter(|(_, n)| **n as f64 >= 0.3 * footprint_cells).map(|(c, _)| *c).collect();
    (!seeds.is_empty()).then_some(seeds)
}

/// Centres (from the start of line 0) of items of `size` along a line of
/// `cell`-wide places, each with `counts` cells of `full` across; a place
/// is filled from a third full, and the end places count by how full they
/// are, for an extent finer than a cell. n items over the
/// filled extent E sit at a pitch of (E − size) / (n − 1), which holds for
/// touching, spaced and overlapping (interleaved) neighbours alike; n is the
/// fewest items whose footprints (give or take 1.5 cells of noise) explain
/// 90 % of the filled places (fewer leave filled places between them; more
/// would only overlap further). Measured `edges` (the faces in depth,
/// from the points) replace the cell estimate of the extent. `anchored` (the depth axis, seen from the front): a lattice
/// shorter than one item is then the front of an item whose back the
/// camera cannot see, placed from the front edge; otherwise one item
/// stands in the middle of its extent.
fn line_lattice(counts: &[usize], full: usize, cell: f64, size: f64, edges: Option<(f64, f64)>, anchored: bool) -> Vec<f64> {
    let filled: Vec<bool> = counts.iter().map(|&n| n >= full.div_ceil(3)).collect();
    let (Some(first), Some(last)) = (filled.iter().position(|&f| f), filled.iter().rposition(|&f| f)) else { return Vec::new() };
    let fraction = |i: usize| (counts[i] as f64 / full.max(1) as f64).min(1.0);
    let (start, end) = edges.unwrap_or(((first as f64 + 1.0 - fraction(first)) * cell, (last as f64 + fraction(last)) * cell));
    let extent = end - start;
    let front_anchored = anchored && edges.is_some();
    let occupied: Vec<f64> = (first..=last).filter(|&i| filled[i]).map(|i| i as f64 * cell + cell / 2.0).collect();
    let most = ((extent / (0.4 * size)).ceil() as usize).max(1) + 1;
    let lattice = |n: usize| -> Vec<f64> {
        let pitch = if n > 1 { (extent - size).max(0.0) / (n - 1) as f64 } else { 0.0 };
        // One item alone stands in the middle of what is seen of it.
        let first = if front_anchored {
            size / 2.0
        } else if n == 1 {
            extent / 2.0
        } else {
            size.min(extent) / 2.0
        };
        (0..n).map(|i| start + first + pitch * i as f64).collect()
    };
    // Items overlap by at most three quarters of their size (interleaved
    // packs): more than that would stand them inside each other.
    let apart = |n: usize| n == 1 || (extent - size) / (n - 1) as f64 >= 0.25 * size;
    let candidates: Vec<usize> = (1..=most).filter(|&n| apart(n)).collect();
    // A lattice with gaps of three cells or more between its items must see
    // them: the places well inside a gap (a cell clear of either item) not
    // all solidly filled. Five touching toothpaste boxes are not four with 1.5 cm
    // between them, which the noise margin alone would accept.
    let gaps_seen = |centres: &[f64]| {
        centres.windows(2).all(|pair| {
            let (lo, hi) = (pair[0] + size / 2.0 + cell, pair[1] - size / 2.0 - cell);
            let inside: Vec<usize> = (first..=last).filter(|&i| (lo..=hi).contains(&(i as f64 * cell + cell / 2.0))).collect();
            // Solidly filled: a gap the sensor blurred is filled in part.
            hi - lo < cell || inside.is_empty() || inside.iter().any(|&i| counts[i] * 10 < full * 9)
        })
    };
    for &n in candidates.iter().filter(|&&n| n < most) {
        let centres = lattice(n);
        let explained = occupied.iter().filter(|&&x| centres.iter().any(|c| (x - c).abs() <= size / 2.0 + 1.5 * cell)).count();
        if explained as f64 >= 0.9 * occupied.len() as f64 && gaps_seen(&centres) {
            return centres;
        }
    }
    lattice(candidates.last().copied().unwrap_or(1))
}
