//! Objects on one surface: a height map of the points above it, quantized
//! to stack levels, connected cells of one level as clusters, and each
//! cluster split into objects by the product's footprint.

use protocol::{Product, Shape};

use super::discs::{disc_mean_shift, discs_from_front_faces, refine};
use super::lattice::split_cluster;
use super::{PerceptionConfig, PlacedObject, Surface};

/// The footprint (width, depth) and whether it is round.
fn footprint_of(product: Option<&Product>) -> Option<(f64, f64, bool)> {
    product.map(|p| (p.width_m, p.depth_m, p.shape == Shape::Cylinder || p.shape == Shape::Cone))
}

/// The points above one surface on a grid of `cell`-wide cells, in the
/// shelf frame's axes: u along the board (right), w into the shelf, both
/// with a 2 cm margin.
struct HeightMap {
    nu: usize,
    nw: usize,
    cell: f64,
    /// The highest point of each cell above the surface.
    height: Vec<f32>,
    /// Where in its cell (in depth) a front face lies, and the farthest
    /// object point: the extent in depth is then measured to the
    /// millimetre, not the cell.
    near: Vec<f32>,
    far: Vec<f32>,
    /// Points on each cell's front face.
    face_n: Vec<u32>,
}

impl HeightMap {
    /// The map of `points` above `surface` and below `upper` (the next
    /// surface up).
    fn build(points: &[[f32; 3]], surface: &Surface, upper: f64, config: &PerceptionConfig) -> Self {
        let cell = config.cell_m;
        let (x0, y0, z0) = (surface.frame.translation.x, surface.frame.translation.y, surface.height_m);
        let width = surface.width_m + 0.04;
        let depth = surface.depth_m + 0.3;
        let (nu, nw) = ((width / cell) as usize + 1, (depth / cell) as usize + 1);
        let mut map = HeightMap {
            nu,
            nw,
            cell,
            height: vec![0f32; nu * nw],
            near: vec![f32::INFINITY; nu * nw],
            far: vec![f32::NEG_INFINITY; nu * nw],
            face_n: vec![0u32; nu * nw],
        };
        let zlo = (z0 + f64::from(config.min_object_height_m)) as f32;
        let zhi = (upper - 0.03).min(z0 + 1.0) as f32;
        // A point's cell, its depth and its height above the board, if it is
        // an object point in the grid.
        let cell_of = |p: &[f32; 3]| -> Option<(usize, f64, f32)> {
            if p[2] <= zlo || p[2] >= zhi {
                return None;
            }
            let u = y0 + 0.02 - f64::from(p[1]);
            let w = f64::from(p[0]) - x0 + 0.02;
            if u < 0.0 || w < 0.0 || u >= width || w >= depth {
                return None;
            }
            Some(((w / cell) as usize * nu + (u / cell) as usize, w, p[2] - z0 as f32))
        };
        for (i, w, h) in points.iter().filter_map(cell_of) {
            if h > map.height[i] {
                map.height[i] = h;
            }
            map.far[i] = map.far[i].max(w as f32);
        }
        // A second pass for the faces: a cell's points below its top (by
        // more than the noise) lie on a front face; their mean depth places
        // the face to the millimetre (the nearest point alone leans forward
        // by the noise).
        let mut face_sum = vec![0f64; nu * nw];
        for (i, w, h) in points.iter().filter_map(cell_of) {
            if h < map.height[i] - 0.01 {
                face_sum[i] += w;
                map.face_n[i] += 1;
            }
        }
        for ((near, &n), sum) in map.near.iter_mut().zip(&map.face_n).zip(&face_sum) {
            if n > 0 {
                *near = (sum / f64::from(n)) as f32;
            }
        }
        map
    }

    /// The lowest clear top level in view: the product height when it is
    /// not known.
    fn lowest_top(&self) -> Option<f64> {
        let mut tops: Vec<f32> = self.height.iter().copied().filter(|h| *h > 0.02).collect();
        if tops.is_empty() {
            return None;
        }
        tops.sort_by(f32::total_cmp);
        Some(f64::from(tops[tops.len() / 10]))
    }

    /// Connected cells of one stack level (4-neighbourhood), each cell's
    /// level its height in products of `h_product`.
    fn clusters(&self, h_product: f64) -> Vec<(u8, Vec<usize>)> {
        let (nu, nw) = (self.nu, self.nw);
        let level = |h: f32| -> u8 {
            let l = (f64::from(h) / h_product).round();
            if f64::from(h) < 0.35 * h_product {
                0
            } else {
                l.clamp(1.0, 5.0) as u8
            }
        };
        let levels: Vec<u8> = self.height.iter().map(|&h| level(h)).collect();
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

    /// The footprint of the smallest clear cluster, for an unknown product.
    fn measured_footprint(&self, clusters: &[(u8, Vec<usize>)]) -> (f64, f64, bool) {
        let smallest = clusters.iter().filter(|(_, c)| c.len() >= 20).min_by_key(|(_, c)| c.len());
        match smallest {
            Some((_, c)) => {
                let (us, ws): (Vec<usize>, Vec<usize>) = c.iter().map(|&i| (i % self.nu, i / self.nu)).unzip();
                let ext = |v: &[usize]| (v.iter().max().unwrap_or(&0) - v.iter().min().unwrap_or(&0) + 1) as f64 * self.cell;
                (ext(&us), ext(&ws), false)
            }
            None => (0.05, 0.05, false),
        }
    }
}

/// The product's footprint as the split sees it.
struct Footprint {
    width: f64,
    depth: f64,
    round: bool,
    /// Cells one product covers.
    cells: f64,
}

/// Object centres (u, w in the map) in one cluster of level `level`, or
/// none when it is a face fragment, noise, or the front edge of a board
/// above.
fn centres_in(map: &HeightMap, level: u8, cells: &[usize], h_product: f64, f: &Footprint) -> Vec<(f64, f64)> {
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
    let seeds = split_cluster(cells, &tops, nu, cell, (f.width, f.depth), f.round, f.cells, (&map.near, &map.far));
    if !f.round {
        // Boxes keep their lattice, which Lloyd's nearest-centre cells
        // would pull off where footprints overlap (interleaving).
        return seeds;
    }
    let centre = |c: usize| ((c % nu) as f64 * cell + cell / 2.0, (c / nu) as f64 * cell + cell / 2.0);
    let seeds = refine(cells, seeds, &centre, f.width.max(f.depth));
    let seeds = disc_mean_shift(&tops, seeds, &centre, f.width.min(f.depth) / 2.0);
    discs_from_front_faces(seeds, cells, &map.near, &map.face_n, nu, cell, f.width.min(f.depth) / 2.0)
}

/// Height map, levels, clusters and their split into objects, for the
/// points above `surface` (and below the next surface up). The product
/// height, when not known, is measured on the first surface and kept in
/// `product_height` for the others.
pub(super) fn objects_on(
    points: &[[f32; 3]],
    index: usize,
    surface: &Surface,
    upper: f64,
    product: Option<&Product>,
    product_height: &mut Option<f64>,
    config: &PerceptionConfig,
) -> Vec<PlacedObject> {
    let map = HeightMap::build(points, surface, upper, config);
    let h_product = match *product_height {
        Some(h) => h,
        None => match map.lowest_top() {
            Some(h) => *product_height.insert(h),
            None => return Vec::new(),
        },
    };
    let clusters = map.clusters(h_product);
    // The footprint: known, or that of the first (smallest clear) cluster.
    let (width, depth, round) = footprint_of(product).unwrap_or_else(|| map.measured_footprint(&clusters));
    let cells = if round { std::f64::consts::PI * width * depth / 4.0 } else { width * depth } / (map.cell * map.cell);
    let footprint = Footprint { width, depth, round, cells };
    let (x0, y0, z0) = (surface.frame.translation.x, surface.frame.translation.y, surface.height_m);
    let mut objects = Vec::new();
    for (l, cluster) in &clusters {
        let seeds = centres_in(&map, *l, cluster, h_product, &footprint);
        tracing::debug!(level = l, cells = cluster.len(), objects = seeds.len(), "cluster split");
        for (u, w) in seeds {
            // Back to the shelf frame (undo the 2 cm margins).
            let (x, y) = (u - 0.02, w - 0.02);
            let position = [x0 + y, y0 - x, z0];
            for s in 0..*l {
                objects.push(PlacedObject {
                    surface: index,
                    x,
                    y,
                    theta: 0.0,
                    stack: s,
                    footprint: [width, depth],
                    position: [position[0], position[1], position[2] + s as f64 * h_product],
                });
            }
        }
    }
    objects
}

/// The bounding box (u min, u max, w min, w max) of a cluster's cells.
pub(super) fn cell_bounds(cells: &[usize], nu: usize) -> (usize, usize, usize, usize) {
    cells.iter().fold((usize::MAX, 0, usize::MAX, 0), |(u0, u1, w0, w1), &c| (u0.min(c % nu), u1.max(c % nu), w0.min(c / nu), w1.max(c / nu)))
}
