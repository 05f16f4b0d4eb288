//! The points above one surface as a height map: per cell the highest
//! point, the front face's depth and the point count. Cells of one stack
//! level connect into clusters, which the product's footprint splits.

use protocol::{Product, Shape};

use super::discs::{disc_mean_shift, discs_from_front_faces, refine};
use super::lattice::split_cluster;
use super::{PerceptionConfig, Surface, WorkPoint};

/// The heights a surface's map takes points from: from 3 cm below it (its
/// band) to 3 cm under the next surface up, `upper`, or 1 m above it.
pub(super) fn heights_of(surface: &Surface, upper: f64) -> (f32, f32) {
    let z0 = surface.height_m;
    ((z0 - 0.03) as f32, (upper - 0.03).min(z0 + 1.0) as f32)
}

/// The footprint (width, depth) and whether it is round.
pub(super) fn footprint_of(product: &Product) -> (f64, f64, bool) {
    (product.width_m, product.depth_m, product.shape == Shape::Cylinder || product.shape == Shape::Cone)
}

/// The points above one surface on a grid of `cell`-wide cells, in the
/// shelf frame's axes: u along the board (right), w into the shelf, both
/// with a 2 cm margin.
pub(super) struct HeightMap {
    pub nu: usize,
    pub nw: usize,
    pub cell: f64,
    /// `1 / cell`.
    per_cell: f64,
    /// The highest point of each cell above the surface.
    pub height: Vec<f32>,
    /// Where in its cell (in depth) a front face lies, and the farthest
    /// object point: the extent in depth is then measured to the
    /// millimetre, not the cell.
    pub near: Vec<f32>,
    pub far: Vec<f32>,
    /// Points on each cell's front face.
    pub face_n: Vec<u32>,
    /// Object points in each cell.
    pub count: Vec<u16>,
    /// A cell holds a point at the edge of the view.
    pub at_edge: Vec<bool>,
    /// The lowest object point of each cell above the surface, and whether
    /// the surface itself is seen in the cell: an object part with the
    /// board seen beneath it floats there (a handle), standing on nothing.
    pub low: Vec<f32>,
    pub surface_seen: Vec<bool>,
    /// Cells of parts that cannot stand alone (`appendages`): they belong
    /// to their object but do not count in fitting the product to it.
    pub appendage: Vec<bool>,
    /// The object points, each placed once, and the indices of the points
    /// on the surface: the later passes read these, not the frame again.
    pub object_points: Vec<PlacedPoint>,
    pub surface_points: Vec<u32>,
    /// A cell belongs to an object: it holds two points or more, or one
    /// beside another such cell (a lone point is a flying pixel or noise;
    /// a far top seen at a grazing angle has one point a cell).
    pub occupied: Vec<bool>,
    /// The map's placement: the surface frame's origin and height, the
    /// heights kept and the map's extent.
    origin: (f64, f64, f64),
    zbottom: f32,
    zlo: f32,
    zhi: f32,
    extent: (f64, f64),
}

/// An object point in the map: its index among the points, its cell, its
/// place (u, w) and its height above the board.
#[derive(Debug, Clone, Copy)]
pub(super) struct PlacedPoint {
    pub index: u32,
    pub cell: u32,
    pub u: f32,
    pub w: f32,
    pub h: f32,
}

/// Where a point falls in the map.
#[derive(Debug, Clone, Copy)]
pub(super) enum Place {
    /// An object point: its cell, its place (u, w) and its height above
    /// the board.
    Object(usize, f64, f64, f32),
    /// On the surface (or under the lowest object height), inside the map,
    /// in this cell.
    Surface(usize),
    /// Outside the map, or above the next surface's reach.
    Outside,
}

impl HeightMap {
    /// The map of `points` above `surface` and below `upper` (the next
    /// surface up).
    pub fn build(points: &[WorkPoint], surface: &Surface, upper: f64, config: &PerceptionConfig) -> Self {
        let cell = config.cell_m;
        let (x0, y0, z0) = (surface.frame.translation.x, surface.frame.translation.y, surface.height_m);
        let width = surface.width_m + 0.04;
        let depth = surface.depth_m + 0.3;
        let (nu, nw) = ((width / cell) as usize + 1, (depth / cell) as usize + 1);
        let mut map = HeightMap {
            nu,
            nw,
            cell,
            per_cell: 1.0 / cell,
            height: vec![0f32; nu * nw],
            near: vec![f32::INFINITY; nu * nw],
            far: vec![f32::NEG_INFINITY; nu * nw],
            face_n: vec![0u32; nu * nw],
            count: vec![0u16; nu * nw],
            at_edge: vec![false; nu * nw],
            low: vec![f32::INFINITY; nu * nw],
            surface_seen: vec![false; nu * nw],
            appendage: vec![false; nu * nw],
            object_points: Vec::new(),
            surface_points: Vec::new(),
            occupied: Vec::new(),
            origin: (x0, y0, z0),
            zlo: (z0 + f64::from(config.min_object_height_m)) as f32,
            zbottom: heights_of(surface, upper).0,
            zhi: heights_of(surface, upper).1,
            extent: (width, depth),
        };
        for (index, wp) in points.iter().enumerate() {
            match map.place(&wp.p) {
                Place::Object(i, u, w, h) => {
                    if h > map.height[i] {
                        map.height[i] = h;
                    }
                    map.low[i] = map.low[i].min(h);
                    map.far[i] = map.far[i].max(w as f32);
                    map.count[i] = map.count[i].saturating_add(1);
                    map.at_edge[i] |= wp.at_edge;
                    map.object_points.push(PlacedPoint { index: index as u32, cell: i as u32, u: u as f32, w: w as f32, h });
                }
                Place::Surface(i) => {
                    map.surface_seen[i] = true;
                    map.surface_points.push(index as u32);
                }
                Place::Outside => {}
            }
        }
        // A second pass for the faces: a cell's points below its top (by
        // more than the noise) lie on a front face; their mean depth places
        // the face to the millimetre (the nearest point alone leans forward
        // by the noise).
        let mut face_sum = vec![0f64; nu * nw];
        for p in &map.object_points {
            let i = p.cell as usize;
            if p.h < map.height[i] - 0.01 {
                face_sum[i] += f64::from(p.w);
                map.face_n[i] += 1;
            }
        }
        for ((near, &n), sum) in map.near.iter_mut().zip(&map.face_n).zip(&face_sum) {
            if n > 0 {
                *near = (sum / f64::from(n)) as f32;
            }
        }
        let count = &map.count;
        map.occupied = (0..nu * nw)
            .map(|i| {
                let (u, w) = (i % nu, i / nu);
                let beside = |ok: bool, j: usize| ok && count[j] > 0;
                count[i] >= 2
                    || (count[i] == 1
                        && (beside(u > 0, i.wrapping_sub(1)) || beside(u + 1 < nu, i + 1) || beside(w > 0, i.wrapping_sub(nu)) || beside(w + 1 < nw, i + nu)))
            })
            .collect();
        map
    }

    /// Where `p` (working frame) falls.
    pub fn place(&self, p: &[f32; 3]) -> Place {
        let (x0, y0, z0) = self.origin;
        let u = y0 + 0.02 - f64::from(p[1]);
        let w = f64::from(p[0]) - x0 + 0.02;
        if u < 0.0 || w < 0.0 || u >= self.extent.0 || w >= self.extent.1 || p[2] >= self.zhi || p[2] < self.zbottom {
            return Place::Outside;
        }
        // (Multiplying by the inverse: a division per point cost a quarter
        // of building the map.)
        let cell = (w * self.per_cell) as usize * self.nu + (u * self.per_cell) as usize;
        if p[2] <= self.zlo {
            return Place::Surface(cell);
        }
        Place::Object(cell, u, w, p[2] - z0 as f32)
    }

    /// Back from map coordinates (u, w) to the surface's shelf frame and
    /// the working frame (bottom, on the surface).
    pub fn to_shelf(&self, u: f64, w: f64) -> ((f64, f64), [f64; 3]) {
        let (x0, y0, z0) = self.origin;
        let (x, y) = (u - 0.02, w - 0.02);
        ((x, y), [x0 + y, y0 - x, z0])
    }

    /// Connected cells of one stack level (4-neighbourhood), each cell's
    /// level its height in products of `h_product`.
    pub fn clusters(&self, h_product: f64) -> Vec<(u8, Vec<usize>)> {
        let (nu, nw) = (self.nu, self.nw);
        let level = |h: f32| -> u8 {
            let l = (f64::from(h) / h_product).round();
            if f64::from(h) < 0.35 * h_product {
                0
            } else {
                l.clamp(1.0, 5.0) as u8
            }
        };
        let levels: Vec<u8> = self.height.iter().zip(&self.occupied).zip(&self.appendage).map(|((&h, &o), &a)| if o && !a { level(h) } else { 0 }).collect();
        let mut label = vec![u32::MAX; nu * nw];
        let mut clusters: Vec<(u8, Vec<usize>)> = Vec::new();
        let mut stack = Vec::new();
        for start in 0..levels.len() {
            if levels[start] == 0 || label[start] != u32::MAX {
                continue;
            }
            let l = levels[start];
            let id = clusters.len() as u32;
            let mut cells = Vec::new();
            label[start] = id;
            stack.push(start);
            while let Some(c) = stack.pop() {
                cells.push(c);
                let (cu, cw) = (c % nu, c / nu);
                let mut visit = |n: usize| {
                    if levels[n] == l && label[n] == u32::MAX {
                        label[n] = id;
                        stack.push(n);
                    }
                };
                if cu > 0 {
                    visit(c - 1);
                }
                if cu + 1 < nu {
                    visit(c + 1);
                }
                if cw > 0 {
                    visit(c - nu);
                }
                if cw + 1 < nw {
                    visit(c + nu);
                }
            }
            clusters.push((l, cells));
        }
        clusters
    }
}

/// The product's footprint as the split sees it.
pub(super) struct Footprint {
    pub width: f64,
    pub depth: f64,
    pub round: bool,
    /// Cells one product covers.
    pub cells: f64,
}

/// Object centres (u, w in the map) in one cluster of level `level`, or
/// none when it is a face fragment, noise, or the front edge of a board
/// above.
pub(super) fn centres_in(map: &HeightMap, level: u8, cells: &[usize], h_product: f64, f: &Footprint) -> Vec<(f64, f64)> {
    let (nu, cell) = (map.nu, map.cell);
    if (cells.len() as f64) < 0.25 * f.cells {
        return Vec::new();
    }
    // A long strip much shallower than the product is the front edge of a
    // board above, seen from below its top, not objects.
    let (umin, umax, wmin, wmax) = cell_bounds(cells, nu);
    let (extent_u, extent_w) = ((umax - umin + 1) as f64 * cell, (wmax - wmin + 1) as f64 * cell);
    if extent_w < 0.5 * f.depth && extent_u > 2.0 * f.width {
        return Vec::new();
    }
    // The tops alone: contact lines and the hollows between nested cans
    // show lower points, which blur the discs' outlines.
    let top = f64::from(level) * h_product;
    let tops: Vec<usize> = cells.iter().copied().filter(|&c| (f64::from(map.height[c]) - top).abs() < 0.008).collect();
    let estimate = (cells.len() as f64 / f.cells).round().max(1.0) as usize;
    if !f.round {
        // Boxes keep their lattice, which Lloyd's nearest-centre cells
        // would pull off where footprints overlap (interleaving).
        return split_cluster(cells, &tops, nu, cell, (f.width, f.depth), f.round, f.cells, estimate, map);
    }
    let centre = |c: usize| ((c % nu) as f64 * cell + cell / 2.0, (c / nu) as f64 * cell + cell / 2.0);
    let radius = f.width.min(f.depth) / 2.0;
    let discs = |seeds: Vec<(f64, f64)>| {
        let seeds = refine(cells, seeds, &centre, f.width.max(f.depth));
        let seeds = disc_mean_shift(&tops, seeds, &centre, radius);
        discs_from_front_faces(seeds, cells, &map.near, &map.face_n, nu, cell, radius)
    };
    let mut found = discs(split_cluster(cells, &tops, nu, cell, (f.width, f.depth), f.round, f.cells, estimate, map));
    // The vote can put one disc between two touching cans (at the corner
    // of an L of them) and find no room for the other: a footprint's
    // worth of the cluster then lies outside every disc. A disc is added
    // where the uncovered cells are, and kept when it covers more of the
    // cluster with every disc clear of the others.
    for _ in 0..2 {
        let share = covered_fraction(map, cells, &found, f);
        if cells.len() as f64 * (1.0 - share) < 0.5 * f.cells {
            break;
        }
        let Some(seed) = uncovered_seed(map, cells, &found, f) else { break };
        let mut seeds = found.clone();
        seeds.push(seed);
        let more = discs(seeds);
        let apart = more.iter().enumerate().all(|(i, a)| more[..i].iter().all(|b| (a.0 - b.0).hypot(a.1 - b.1) >= 1.6 * radius));
        if !apart || covered_fraction(map, cells, &more, f) <= share {
            break;
        }
        tracing::debug!(level, discs = more.len(), "a disc added where the cluster was unexplained");
        found = more;
    }
    found
}

/// Where a disc missing from `centres` stands: around the uncovered cell
/// of `cells` farthest from every centre, the mean of the uncovered cells
/// within a footprint's radius of it.
fn uncovered_seed(map: &HeightMap, cells: &[usize], centres: &[(f64, f64)], f: &Footprint) -> Option<(f64, f64)> {
    let centre = |c: usize| ((c % map.nu) as f64 * map.cell + map.cell / 2.0, (c / map.nu) as f64 * map.cell + map.cell / 2.0);
    let reach = f.width.max(f.depth) / 2.0 + 1.5 * map.cell;
    let nearest = |(u, w): (f64, f64)| centres.iter().map(|&(cu, cw)| (u - cu).hypot(w - cw)).fold(f64::INFINITY, f64::min);
    let uncovered: Vec<(f64, f64)> = cells.iter().map(|&c| centre(c)).filter(|&p| nearest(p) > reach).collect();
    let far = uncovered.iter().copied().max_by(|a, b| nearest(*a).total_cmp(&nearest(*b)))?;
    let radius = f.width.min(f.depth) / 2.0;
    let near: Vec<&(f64, f64)> = uncovered.iter().filter(|p| (p.0 - far.0).hypot(p.1 - far.1) <= radius).collect();
    let n = near.len() as f64;
    Some((near.iter().map(|p| p.0).sum::<f64>() / n, near.iter().map(|p| p.1).sum::<f64>() / n))
}

/// The share of a segment's or cluster's cells the stacks' footprints
/// must cover for the stacks to explain it.
pub(super) const EXPLAINED_FRACTION: f64 = 0.85;

/// The share of `cells` inside some footprint centred at `centres`, give
/// or take 1.5 cells.
pub(super) fn covered_fraction(map: &HeightMap, cells: &[usize], centres: &[(f64, f64)], f: &Footprint) -> f64 {
    if cells.is_empty() {
        return 1.0;
    }
    let slack = 1.5 * map.cell;
    let inside = |(u, w): (f64, f64)| {
        centres.iter().any(|&(cu, cw)| {
            if f.round {
                (u - cu).hypot(w - cw) <= f.width.max(f.depth) / 2.0 + slack
            } else {
                (u - cu).abs() <= f.width / 2.0 + slack && (w - cw).abs() <= f.depth / 2.0 + slack
            }
        })
    };
    let centre = |c: usize| ((c % map.nu) as f64 * map.cell + map.cell / 2.0, (c / map.nu) as f64 * map.cell + map.cell / 2.0);
    cells.iter().filter(|&&c| inside(centre(c))).count() as f64 / cells.len() as f64
}

/// The bounding box (u min, u max, w min, w max) of a cluster's cells.
pub(super) fn cell_bounds(cells: &[usize], nu: usize) -> (usize, usize, usize, usize) {
    cells.iter().fold((usize::MAX, 0, usize::MAX, 0), |(u0, u1, w0, w1), &c| (u0.min(c % nu), u1.max(c % nu), w0.min(c / nu), w1.max(c / nu)))
}
