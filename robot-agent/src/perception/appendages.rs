//! Parts of an object that cannot stand alone: a mug's or a jug's handle,
//! a bottle's moulded grip. Such a part floats: its lowest point is high
//! above the board and the board is seen beneath it. It belongs to the
//! object beside it, never to an object of its own, and it does not count
//! when the product is fitted to the object (it lies outside the
//! product's footprint, and would pull the fit off the body).
//!
//! Two cases:
//! - the part is seen apart from its body (the sensor lost its joins): a
//!   small segment that floats, next to a larger one no lower than it, is
//!   merged into that one;
//! - the part is seen joined to its body: a group of floating cells at the
//!   side of a segment is marked, kept in the object, left out of the fit.
//!
//! Touching products stand on the board (or on each other) and never
//! float, so they stay apart as before.

use super::height_map::HeightMap;
use super::segments::Segment;

/// A cell floats when the board is seen in it and its lowest object point
/// is this high: above the noise of the board's points (the lowest object
/// height is 12 mm).
const FLOATING_LOW_M: f32 = 0.015;
/// A part joined to its body floats higher than a body's front face ever
/// starts (whose lowest points may be lost at the contact with the board).
const JOINED_LOW_M: f32 = 0.03;
/// How far below its body's top a joined part's lowest point lies at
/// least, and how tall some cell of it shows.
const HANGS_BELOW_TOP_M: f32 = 0.02;
const BAR_HEIGHT_M: f32 = 0.015;
/// How far a part seen apart may lie from its body.
const MAX_GAP_M: f64 = 0.05;
/// A part is at most this share of its body's cells.
const MAX_SHARE: f64 = 1.0 / 3.0;

/// Merges floating parts seen apart into their bodies and marks the
/// floating parts of every segment in `map.appendage`. `label` (the
/// segment of each cell) follows the merges; a merged segment is left
/// empty.
pub(super) fn attach_appendages(map: &mut HeightMap, segments: &mut [Segment], label: &mut [u32]) {
    let tops: Vec<f32> = segments.iter().map(|s| s.cells.iter().map(|&c| map.height[c]).fold(0.0, f32::max)).collect();
    for part in 0..segments.len() {
        let cells = &segments[part].cells;
        if cells.is_empty() || cells.iter().filter(|&&c| floats(map, c, FLOATING_LOW_M)).count() * 5 < cells.len() * 3 {
            continue;
        }
        let Some(body) = nearest_body(map, segments, part, &tops) else { continue };
        tracing::debug!(cells = segments[part].cells.len(), into = segments[body].cells.len(), "a floating part merged into its body");
        let moved = std::mem::take(&mut segments[part].cells);
        for &c in &moved {
            label[c] = body as u32;
            map.appendage[c] = true;
        }
        let points = std::mem::take(&mut segments[part].points);
        let truncated = segments[part].truncated;
        let body = &mut segments[body];
        body.cells.extend(moved);
        body.points.extend(points);
        body.truncated |= truncated;
    }
    for segment in segments.iter() {
        mark_joined_parts(map, segment);
    }
}

/// The segment `part` belongs to: the nearest one within the gap that is
/// at least three times its size and whose top is no lower than its own.
fn nearest_body(map: &HeightMap, segments: &[Segment], part: usize, tops: &[f32]) -> Option<usize> {
    let nu = map.nu;
    let cells = &segments[part].cells;
    let reach = (MAX_GAP_M / map.cell).ceil() as i64 + 1;
    let (u0, u1, w0, w1) = bounds(cells, nu);
    let mut best: Option<(i64, usize)> = None;
    for (other, segment) in segments.iter().enumerate() {
        if other == part || (segment.cells.len() as f64) * MAX_SHARE < cells.len() as f64 || tops[other] + 0.01 < tops[part] {
            continue;
        }
        for &c in &segment.cells {
            let (u, w) = ((c % nu) as i64, (c / nu) as i64);
            if u < u0 - reach || u > u1 + reach || w < w0 - reach || w > w1 + reach {
                continue;
            }
            let d = cells.iter().map(|&p| ((p % nu) as i64 - u).pow(2) + ((p / nu) as i64 - w).pow(2)).min().unwrap_or(i64::MAX);
            if d <= reach * reach && best.is_none_or(|(b, _)| d < b) {
                best = Some((d, other));
            }
        }
    }
    best.map(|(_, body)| body)
}

/// Marks the groups of floating cells at the side of `segment` (4-connected,
/// two cells or more, at most a third of the rest, their centre outside
/// the middle half of the rest's width along the board, some cell of
/// them a bar's height tall). A floating group
/// in front of a body's middle is no part: it is what a back-row object
/// shows above the front row.
fn mark_joined_parts(map: &mut HeightMap, segment: &Segment) {
    let nu = map.nu;
    // A part hangs below its body's top: the edge of a low box, whose
    // cells hold its top alone with the board beside it, is no part.
    let top = segment.cells.iter().map(|&c| map.height[c]).fold(0.0, f32::max);
    let floats = |c: usize| floats(map, c, JOINED_LOW_M) && map.low[c] < top - HANGS_BELOW_TOP_M;
    let floating: Vec<usize> = segment.cells.iter().copied().filter(|&c| floats(c) && !map.appendage[c]).collect();
    if floating.len() < 2 {
        return;
    }
    let rest: Vec<usize> = segment.cells.iter().copied().filter(|&c| !floats(c) && !map.appendage[c]).collect();
    if rest.is_empty() {
        return;
    }
    let (u0, u1, _, _) = bounds(&rest, nu);
    let (middle, half) = ((u0 + u1) as f64 / 2.0, (u1 - u0 + 1) as f64 / 2.0);
    let index: std::collections::HashMap<usize, usize> = floating.iter().enumerate().map(|(i, &c)| (c, i)).collect();
    let mut members: Option<std::collections::HashSet<usize>> = None;
    let mut seen = vec![false; floating.len()];
    for start in 0..floating.len() {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        let mut group = vec![floating[start]];
        let mut next = 0;
        while next < group.len() {
            let c = group[next];
            next += 1;
            let (u, w) = (c % nu, c / nu);
            let neighbours = [(u > 0).then(|| c - 1), (u + 1 < nu).then(|| c + 1), (w > 0).then(|| c - nu), Some(c + nu)];
            for n in neighbours.into_iter().flatten() {
                if let Some(&i) = index.get(&n) {
                    if !seen[i] {
                        seen[i] = true;
                        group.push(n);
                    }
                }
            }
        }
        let centre = group.iter().map(|&c| (c % nu) as f64).sum::<f64>() / group.len() as f64;
        // A handle's bar shows its height, not a top alone.
        let upright = group.iter().any(|&c| map.height[c] - map.low[c] >= BAR_HEIGHT_M);
        if upright && group.len() >= 2 && (group.len() as f64) <= MAX_SHARE * rest.len() as f64 && (centre - middle).abs() > half / 2.0 {
            let members = members.get_or_insert_with(|| segment.cells.iter().copied().collect());
            let part = grow_part(map, members, group, middle, top);
            tracing::debug!(cells = part.len(), "a floating part of an object left out of the fit");
            for c in part {
                map.appendage[c] = true;
            }
        }
    }
}

/// The whole part around its floating cells `group`: where the body
/// hides the board beneath it, a part's cells do not float, but they still
/// hold no point near the board and hang below the body's top. The part
/// grows through such cells of the segment (`members`) away from the
/// body's middle (column `middle`), never towards it.
fn grow_part(map: &HeightMap, members: &std::collections::HashSet<usize>, group: Vec<usize>, middle: f64, top: f32) -> Vec<usize> {
    let nu = map.nu;
    let offset = |c: usize| ((c % nu) as f64 - middle).abs();
    let inner = group.iter().map(|&c| offset(c)).fold(f64::INFINITY, f64::min) - 2.0;
    let hangs = |c: usize| map.low[c] > JOINED_LOW_M && map.low[c] < top - HANGS_BELOW_TOP_M && offset(c) >= inner;
    let mut part: std::collections::HashSet<usize> = group.iter().copied().collect();
    let mut queue = group;
    while let Some(c) = queue.pop() {
        let (u, w) = (c % nu, c / nu);
        let neighbours = [(u > 0).then(|| c - 1), (u + 1 < nu).then(|| c + 1), (w > 0).then(|| c - nu), Some(c + nu)];
        for n in neighbours.into_iter().flatten() {
            if members.contains(&n) && !map.appendage[n] && !part.contains(&n) && hangs(n) {
                part.insert(n);
                queue.push(n);
            }
        }
    }
    part.into_iter().collect()
}

/// Cell `c` holds object points, all higher than `low`, with the board
/// seen beneath them.
fn floats(map: &HeightMap, c: usize, low: f32) -> bool {
    map.occupied[c] && map.surface_seen[c] && map.low[c] > low
}

/// The bounding box (u min, u max, w min, w max) of `cells`, as signed
/// indices.
fn bounds(cells: &[usize], nu: usize) -> (i64, i64, i64, i64) {
    cells.iter().fold((i64::MAX, i64::MIN, i64::MAX, i64::MIN), |(u0, u1, w0, w1), &c| {
        let (u, w) = ((c % nu) as i64, (c / nu) as i64);
        (u0.min(u), u1.max(u), w0.min(w), w1.max(w))
    })
}
