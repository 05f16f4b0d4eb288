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

/// Height map, levels, clusters and their split into objects, for the
/// points above `surface` (and below the next surface up).
pub(super) fn objects_on(
    points: &[[f32; 3]],
    index: usize,
    surface: &Surface,
    upper: f64,
    product: Option<&Product>,
    product_height: &mut Option<f64>,
    config: &PerceptionConfig,
) -> Vec<PlacedObject> {
    let cell = config.cell_m;
    // Shelf-frame coordinates: u = along the board (right), w = depth.
    let (x0, y0, z0) = (surface.frame.translation.x, surface.frame.translation.y, surface.height_m);
    let width = surface.width_m + 0.04;
    let depth = surface.depth_m + 0.3;
    let (nu, nw) = ((width / cell) as usize + 1, (depth / cell) as usize + 1);
    let mut height = vec![0f32; nu * nw];
    // Where in its cell (in depth) a front face lies, and the farthest
    // object point: the extent in depth is then measured to the
    // millimetre, not the cell.
    let mut near = vec![f32::INFINITY; nu * nw];
    let mut far = vec![f32::NEG_INFINITY; nu * nw];

    let zlo = (z0 + f64::from(config.min_object_height_m)) as f32;
    let zhi = (upper - 0.03).min(z0 + 1.0) as f32;
    // A point's cell, its depth and its height above the board, if it is an
    // object point in the grid.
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
        if h > height[i] {
            height[i] = h;
        }
        far[i] = far[i].max(w as f32);
    }
    // A second pass for the faces: a cell's points below its top (by more
    // than the noise) lie on a front face; their mean depth places the face
    // to the millimetre (the nearest point alone leans forward by the noise).
    let mut face_sum = vec![0f64; nu * nw];
    let mut face_n = vec![0u32; nu * nw];
    for (i, w, h) in points.iter().filter_map(cell_of) {
        if h < height[i] - 0.01 {
            face_sum[i] += w;
            face_n[i] += 1;
        }
    }
    for i in 0..near.len() {
        if face_n[i] > 0 {
            near[i] = (face_sum[i] / f64::from(face_n[i])) as f32;
        }
    }
    // The product height: known, or the lowest clear top level in view.
    let h_product = match *product_height {
        Some(h) => h,
        None => {
            let mut tops: Vec<f32> = height.iter().copied().filter(|h| *h > 0.02).collect();
            if tops.is_empty() {
                return Vec::new();
            }
            tops.sort_by(f32::total_cmp);
            let h = f64::from(tops[tops.len() / 10]);
            *product_height = Some(h);
            h
        }
    };
    let level = |h: f32| -> u8 {
        let l = (f64::from(h) / h_product).round();
        if f64::from(h) < 0.35 * h_product {
            0
        } else {
            l.clamp(1.0, 5.0) as u8
        }
    };
    let levels: Vec<u8> = height.iter().map(|&h| level(h)).collect();
    // Connected cells of one level (4-neighbourhood).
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
    // The footprint: known, or that of the first (smallest clear) cluster.
    let (fw, fd, round) = footprint_of(product).unwrap_or_else(|| {
        let smallest = clusters.iter().filter(|(_, c)| c.len() >= 20).min_by_key(|(_, c)| c.len());
        match smallest {
            Some((_, c)) => {
                let (us, ws): (Vec<usize>, Vec<usize>) = c.iter().map(|&i| (i % nu, i / nu)).unzip();
                let ext = |v: &[usize]| (v.iter().max().unwrap_or(&0) - v.iter().min().unwrap_or(&0) + 1) as f64 * cell;
                (ext(&us), ext(&ws), false)
            }
            None => (0.05, 0.05, false),
        }
    });
    let footprint_cells = if round { std::f64::consts::PI * fw * fd / 4.0 } else { fw * fd } / (cell * cell);
    let centre = |c: usize| ((c % nu) as f64 * cell + cell / 2.0, (c / nu) as f64 * cell + cell / 2.0);
    let mut objects = Vec::new();
    for (l, cells) in &clusters {
        if (cells.len() as f64) < 0.25 * footprint_cells {
            continue; // a face fragment or noise
        }
        // A long strip much shallower than the product is the front edge of
        // a board above, seen from below its top, not objects.
        let (umin, umax, wmin, wmax) = cell_bounds(cells, nu);
        let (extent_u, extent_w) = ((umax - umin + 1) as f64 * cell, (wmax - wmin + 1) as f64 * cell);
        if extent_w < 0.5 * fd && extent_u > 2.0 * fw {
            continue;
        }
        // The tops alone: contact lines and the hollows between nested cans
        // show lower points, which blur the discs' outlines.
        let top = f64::from(*l) * h_product;
        let tops: Vec<usize> = cells.iter().copied().filter(|&c| (f64::from(height[c]) - top).abs() < 0.008).collect();
        let seeds = split_cluster(cells, &tops, nu, cell, (fw, fd), round, footprint_cells, (&near, &far));
        // Lloyd's nearest-centre cells suit discs; boxes keep their
        // lattice, which overlapping (interleaved) footprints would pull off.
        let mut seeds = if round { refine(cells, seeds, &centre, fw.max(fd)) } else { seeds };
        if round {
            seeds = disc_mean_shift(&tops, seeds, &centre, fw.min(fd) / 2.0);
            seeds = discs_from_front_faces(seeds, cells, &near, &face_n, nu, cell, fw.min(fd) / 2.0);
        }
        tracing::debug!(level = l, cells = cells.len(), objects = seeds.len(), "cluster split");
        for (u, w) in seeds {
            // Back to the shelf frame (undo the 2 cm margins).
            let (x, y) = (u - 0.02, w - 0.02);
            let position = [x0 + y, y0 - x, z0];
            for s in 0..*l {
                objects.push(PlacedObject { surface: index, x, y, theta: 0.0, stack: s, footprint: [fw, fd], position: [position[0], position[1], position[2] + s as f64 * h_product] });
            }
        }
    }
    objects
}

/// The bounding box (u min, u max, w min, w max) of a cluster's cells.
pub(super) fn cell_bounds(cells: &[usize], nu: usize) -> (usize, usize, usize, usize) {
    cells.iter().fold((usize::MAX, 0, usize::MAX, 0), |(u0, u1, w0, w1), &c| (u0.min(c % nu), u1.max(c % nu), w0.min(c / nu), w1.max(c / nu)))
}
