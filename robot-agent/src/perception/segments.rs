//! Connected segments of a height map (the objects standing on a surface,
//! whatever they are) and each segment's oriented bounding box: what PCL's
//! tabletop pipeline reports for its Euclidean clusters, found on the
//! height map's cells instead of a k-d tree.

use super::height_map::HeightMap;

/// One connected segment: its cells and its points (u, w, height).
pub(super) struct Segment {
    pub cells: Vec<usize>,
    pub points: Vec<[f32; 3]>,
    /// A cell touches the map's border or holds a point at the edge of the
    /// view.
    pub truncated: bool,
}

/// The segments of `map` (8-connected occupied cells), and the label of
/// each cell (`u32::MAX`: none). Every point in the map is marked in
/// `claimed`.
pub(super) fn segments(map: &HeightMap, claimed: &mut [bool]) -> (Vec<Segment>, Vec<u32>) {
    let (nu, nw) = (map.nu, map.nw);
    let occupied = &map.occupied;
    let mut label = vec![u32::MAX; nu * nw];
    let mut segments: Vec<Segment> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..occupied.len() {
        if !occupied[start] || label[start] != u32::MAX {
            continue;
        }
        let id = segments.len() as u32;
        let mut cells = Vec::new();
        let mut truncated = false;
        label[start] = id;
        stack.push(start);
        while let Some(c) = stack.pop() {
            cells.push(c);
            let (cu, cw) = (c % nu, c / nu);
            truncated |= map.at_edge[c] || cu == 0 || cw == 0 || cu + 1 == nu || cw + 1 == nw;
            for dw in -1i64..=1 {
                for du in -1i64..=1 {
                    let (u, w) = (cu as i64 + du, cw as i64 + dw);
                    if (du, dw) == (0, 0) || u < 0 || w < 0 || u >= nu as i64 || w >= nw as i64 {
                        continue;
                    }
                    let n = w as usize * nu + u as usize;
                    if occupied[n] && label[n] == u32::MAX {
                        label[n] = id;
                        stack.push(n);
                    }
                }
            }
        }
        segments.push(Segment { cells, points: Vec::new(), truncated });
    }
    for p in &map.object_points {
        let l = label[p.cell as usize];
        if l != u32::MAX {
            segments[l as usize].points.push([p.u, p.w, p.h]);
        }
        claimed[p.index as usize] = true;
    }
    for &i in &map.surface_points {
        claimed[i as usize] = true;
    }
    (segments, label)
}

/// An oriented box in map coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Box2 {
    pub centre: (f64, f64),
    /// Angle of the width axis from the map's u axis, within ±45°.
    pub yaw: f64,
    pub width: f64,
    pub depth: f64,
    pub height: f64,
    /// Lowest point's height (5th percentile) above the surface.
    pub bottom: f64,
}

/// The smallest-area box around the segment's cells (rotating calipers on
/// the hull of the cell corners), its extents then measured on the points,
/// and its height the 98th percentile of the points' heights.
pub(super) fn oriented_box(segment: &Segment, map: &HeightMap) -> Box2 {
    let (nu, cell) = (map.nu, map.cell);
    let mut corners: Vec<(f64, f64)> = Vec::with_capacity(segment.cells.len() * 4);
    for &c in &segment.cells {
        let (u, w) = ((c % nu) as f64 * cell, (c / nu) as f64 * cell);
        corners.extend([(u, w), (u + cell, w), (u, w + cell), (u + cell, w + cell)]);
    }
    let hull = convex_hull(corners);
    let mut best = (f64::INFINITY, 0.0);
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let angle = (b.1 - a.1).atan2(b.0 - a.0);
        let (c, s) = (angle.cos(), angle.sin());
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        for p in &hull {
            let (x, y) = (p.0 * c + p.1 * s, -p.0 * s + p.1 * c);
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        let area = (hi.0 - lo.0) * (hi.1 - lo.1);
        if area < best.0 - 1e-12 {
            best = (area, angle);
        }
    }
    // The width axis: the one nearer the board's direction (u).
    let quarter = std::f64::consts::FRAC_PI_2;
    let mut yaw = best.1.rem_euclid(quarter);
    if yaw > quarter / 2.0 {
        yaw -= quarter;
    }
    let (c, s) = (yaw.cos(), yaw.sin());
    // Extents on the points themselves.
    let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
    let mut heights: Vec<f32> = Vec::with_capacity(segment.points.len());
    for p in &segment.points {
        let (u, w) = (f64::from(p[0]), f64::from(p[1]));
        let (x, y) = (u * c + w * s, -u * s + w * c);
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
        heights.push(p[2]);
    }
    let (x, y) = ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0);
    let centre = (x * c - y * s, x * s + y * c);
    let quantile = |heights: &mut Vec<f32>, q: f64| -> f64 {
        if heights.is_empty() {
            return 0.0;
        }
        let k = ((heights.len() - 1) as f64 * q) as usize;
        f64::from(*heights.select_nth_unstable_by(k, f32::total_cmp).1)
    };
    let height = quantile(&mut heights, 0.98);
    let bottom = quantile(&mut heights, 0.05);
    Box2 { centre, yaw, width: (hi.0 - lo.0).max(0.0), depth: (hi.1 - lo.1).max(0.0), height, bottom }
}

/// Andrew's monotone chain, counter-clockwise, without collinear points.
fn convex_hull(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(points.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 { Box::new(points.iter()) } else { Box::new(points.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hull_of_a_square_is_its_corners() {
        let mut points = vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.5, 0.5), (0.5, 0.0)];
        points.reverse();
        let hull = convex_hull(points);
        assert_eq!(hull.len(), 4, "{hull:?}");
        for corner in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
            assert!(hull.contains(&corner));
        }
    }
}
