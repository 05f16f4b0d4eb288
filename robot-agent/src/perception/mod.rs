//! Perception (paper Sec. III-F): from one depth frame to the shelf
//! surfaces and the objects on them, in the shelf frame that goal inference
//! and action execution use.
//!
//! The pipeline, all in one pass or a few over the frame's points, at full
//! resolution (no voxel grid):
//! 1. Into the working frame: `base_link` when the camera pose is known;
//!    otherwise the frame of the dominant support plane (RANSAC), x along
//!    the camera's horizontal view, z up.
//! 2. Crop to the workspace.
//! 3. Horizontal surfaces: peaks of a 2 mm height histogram. A peak is an
//!    object-top plane, not a board, when the objects' front faces are seen
//!    just below its front outline; several boards are found at once.
//! 4. Per board: a 5 mm height map of the points above it, each cell
//!    quantized to a stack level by the product height (known, or measured
//!    from the first object, as the paper does).
//! 5. Objects: connected cells of one level; merged clusters of touching
//!    objects (the paper's limitation 2) are split with the product's
//!    footprint: erosion for round products, a footprint lattice for boxes,
//!    then a Lloyd refinement of the centres.
//! 6. A stack of level L yields L objects, levels 0 to L − 1.

pub mod cloud;
pub mod bench;
pub mod pcd;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use protocol::{Product, Shape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use thiserror::Error;

pub use cloud::OrganizedCloud;

/// Why a frame could not be perceived.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PerceptionError {
    #[error("the cloud has no points")]
    EmptyCloud,
    #[error("the cloud has no valid (finite) point")]
    NoValidPoints,
    #[error("no horizontal support surface in view ({points} points in the workspace)")]
    NoSurface { points: usize },
    #[error("{name} ({width:.3} × {depth:.3} m) is larger than the shelf surface in view ({surface_width:.3} × {surface_depth:.3} m)")]
    ProductTooLarge { name: String, width: f64, depth: f64, surface_width: f64, surface_depth: f64 },
    #[error("invalid product: {0}")]
    BadProduct(String),
}

/// Tunables, with the values the benchmark was measured with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerceptionConfig {
    /// Workspace in `base_link` (metres), min and max corners, when the
    /// camera pose is known.
    pub crop_min: [f32; 3],
    pub crop_max: [f32; 3],
    /// Workspace in the support plane's frame (z up from the plane) when it
    /// is not: the plane itself must stay in.
    pub plane_crop_min: [f32; 3],
    pub plane_crop_max: [f32; 3],
    /// Height histogram bin.
    pub bin_m: f32,
    /// Points a horizontal surface needs.
    pub min_surface_points: usize,
    /// Half thickness of a surface's band of points.
    pub band_m: f32,
    /// Points below this height above a surface belong to it, not to objects.
    pub min_object_height_m: f32,
    /// Height-map cell.
    pub cell_m: f64,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig {
            crop_min: [0.1, -1.5, 0.05],
            crop_max: [2.0, 1.5, 2.2],
            plane_crop_min: [-3.0, -3.0, -0.03],
            plane_crop_max: [3.0, 3.0, 1.5],
            bin_m: 0.002,
            min_surface_points: 400,
            band_m: 0.006,
            min_object_height_m: 0.012,
            cell_m: 0.005,
        }
    }
}

/// A horizontal support surface (a board).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Surface {
    /// Height in the working frame.
    pub height_m: f64,
    /// The board's shelf frame in the working frame: origin at the front
    /// edge and the left end of the part in view, x to the right, y in.
    #[serde(skip)]
    pub frame: Isometry3<f64>,
    /// Extent in view along the board and into the shelf.
    pub width_m: f64,
    pub depth_m: f64,
    pub points: usize,
}

/// One perceived object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacedObject {
    /// Index into [`Perception::surfaces`].
    pub surface: usize,
    /// Bottom centre in the surface's shelf frame, yaw, stack level.
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub stack: u8,
    /// Width and depth of its footprint.
    pub footprint: [f64; 2],
    /// Its centre (bottom) in the working frame.
    pub position: [f64; 3],
}

/// What one frame shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Perception {
    pub surfaces: Vec<Surface>,
    pub objects: Vec<PlacedObject>,
    /// The product height stacks were counted with.
    pub product_height_m: f64,
    /// The working frame in the cloud's frame.
    #[serde(skip)]
    pub working_frame: Isometry3<f64>,
    pub points_in_workspace: usize,
}

/// Perceives one frame. `camera_in_base`: the camera's pose (then the
/// working frame is `base_link`); without it the dominant support plane is
/// found and used. `product`: what stands on the shelf (its footprint splits
/// touching objects and its height counts stacks); without it the first
/// object found sets the height and footprint.
pub fn perceive(cloud: &OrganizedCloud, camera_in_base: Option<&Isometry3<f64>>, product: Option<&Product>, config: &PerceptionConfig) -> Result<Perception, PerceptionError> {
    if cloud.points.is_empty() {
        return Err(PerceptionError::EmptyCloud);
    }
    if let Some(p) = product {
        protocol::Validate::validate(p).map_err(|e| PerceptionError::BadProduct(e.to_string()))?;
    }
    // 1. The working frame.
    let working_frame = match camera_in_base {
        Some(pose) => *pose,
        None => dominant_plane_frame(cloud)?,
    };
    let t = working_frame.cast::<f32>();
    // 2. Crop, transforming as we go.
    let (lo, hi) = if camera_in_base.is_some() { (config.crop_min, config.crop_max) } else { (config.plane_crop_min, config.plane_crop_max) };
    let mut points: Vec<[f32; 3]> = Vec::with_capacity(cloud.points.len() / 2);
    for p in &cloud.points {
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
            continue;
        }
        let q = t * Point3::new(p[0], p[1], p[2]);
        if q.x >= lo[0] && q.x <= hi[0] && q.y >= lo[1] && q.y <= hi[1] && q.z >= lo[2] && q.z <= hi[2] {
            points.push([q.x, q.y, q.z]);
        }
    }
    if points.is_empty() && cloud.valid_count() == 0 {
        return Err(PerceptionError::NoValidPoints);
    }
    // 3. Surfaces.
    let surfaces = find_surfaces(&points, config);
    if surfaces.is_empty() {
        return Err(PerceptionError::NoSurface { points: points.len() });
    }
    if let Some(p) = product {
        let widest = surfaces.iter().map(|s| (s.width_m, s.depth_m)).fold((0.0f64, 0.0f64), |a, b| (a.0.max(b.0), a.1.max(b.1)));
        if p.width_m.min(p.depth_m) > widest.0.max(widest.1) || (p.width_m > widest.0 && p.depth_m > widest.0) {
            return Err(PerceptionError::ProductTooLarge { name: p.name.clone(), width: p.width_m, depth: p.depth_m, surface_width: widest.0, surface_depth: widest.1 });
        }
    }
    // 4–6. Objects per surface.
    let mut objects = Vec::new();
    let mut product_height = product.map(|p| p.height_m);
    for (index, surface) in surfaces.iter().enumerate() {
        let upper = surfaces.iter().map(|s| s.height_m).filter(|&h| h > surface.height_m + 0.05).fold(f64::INFINITY, f64::min);
        objects.extend(objects_on(&points, index, surface, upper, product, &mut product_height, config));
    }
    Ok(Perception { surfaces, objects, product_height_m: product_height.unwrap_or(0.0), working_frame, points_in_workspace: points.len() })
}

/// A frame with z along the dominant support plane's normal (towards the
/// camera), origin on the plane below the camera, x across the board's
/// front edge. The support plane is the largest one (RANSAC, 1 cm) facing
/// up in the image: the camera is assumed to have little roll.
fn dominant_plane_frame(cloud: &OrganizedCloud) -> Result<Isometry3<f64>, PerceptionError> {
    let valid: Vec<Vector3<f64>> = cloud.valid().step_by(7).map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))).collect();
    if valid.len() < 3 {
        return Err(if valid.is_empty() { PerceptionError::NoValidPoints } else { PerceptionError::NoSurface { points: valid.len() } });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let sample: Vec<&Vector3<f64>> = (0..2000.min(valid.len())).map(|_| &valid[rng.random_range(0..valid.len())]).collect();
    let mut best: Option<(usize, Vector3<f64>, f64)> = None;
    for _ in 0..300 {
        let (a, b, c) = (&valid[rng.random_range(0..valid.len())], &valid[rng.random_range(0..valid.len())], &valid[rng.random_range(0..valid.len())]);
        let n = (b - a).cross(&(c - a));
        if n.norm() < 1e-9 {
            continue;
        }
        let mut n = n.normalize();
        let mut d = -n.dot(a);
        if d < 0.0 {
            n = -n;
            d = -d;
        }
        // A support surface faces up in the image (optical −y), as it does
        // for a head camera without roll; the product faces standing across
        // the view do not.
        if -n.y < 0.3 {
            continue;
        }
        let inliers = sample.iter().filter(|p| (n.dot(p) + d).abs() < 0.01).count();
        if best.as_ref().is_none_or(|(k, _, _)| inliers > *k) {
            best = Some((inliers, n, d));
        }
    }
    let Some((_, mut n, mut d)) = best else { return Err(PerceptionError::NoSurface { points: valid.len() }) };
    // The camera (origin) is above the plane: orient the normal towards it.
    if d < 0.0 {
        n = -n;
        d = -d;
    }
    // x: the optical axis (camera z) projected onto the plane.
    let view = Vector3::z();
    let mut x = view - n * view.dot(&n);
    if x.norm() < 1e-6 {
        x = Vector3::x() - n * n.x;
    }
    let x = x.normalize();
    let y = n.cross(&x);
    let rotation = Rotation3::from_basis_unchecked(&[x, y, n]);
    // The plane point below the camera becomes the origin (height 0).
    let origin = -n * d;
    let plane_in_camera = Isometry3::from_parts(Translation3::from(origin), UnitQuaternion::from_rotation_matrix(&rotation));
    let camera_in_plane = plane_in_camera.inverse();
    // Turn x to face the board's front edge: the direction in which the
    // most plane points sit at the near end (a straight edge across it).
    let on_plane: Vec<(f64, f64)> = valid
        .iter()
        .map(|p| camera_in_plane * Point3::from(*p))
        .filter(|p| p.z.abs() < 0.01)
        .map(|p| (p.x, p.y))
        .collect();
    let yaw = front_edge_yaw(&on_plane);
    Ok(Isometry3::rotation(Vector3::z() * -yaw) * camera_in_plane)
}

/// The yaw (within ±60°) of the direction whose near end gathers the most
/// points within 1 cm: a straight front edge lies across it.
fn front_edge_yaw(points: &[(f64, f64)]) -> f64 {
    if points.len() < 50 {
        return 0.0;
    }
    let mut best = (0usize, 0.0f64);
    for step in -60i32..=60 {
        let yaw = f64::from(step).to_radians();
        let (c, s) = (yaw.cos(), yaw.sin());
        let mut along: Vec<f64> = points.iter().map(|(x, y)| x * c + y * s).collect();
        let k = along.len() / 200;
        let (_, near, _) = along.select_nth_unstable_by(k, f64::total_cmp);
        let near = *near;
        let count = along.iter().filter(|&&a| a < near + 0.01).count();
        if count > best.0 {
            best = (count, yaw);
        }
    }
    best.1
}

fn find_surfaces(points: &[[f32; 3]], config: &PerceptionConfig) -> Vec<Surface> {
    let (zmin, zmax) = points.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| (a.min(p[2]), b.max(p[2])));
    if zmax.partial_cmp(&zmin) != Some(std::cmp::Ordering::Greater) {
        return Vec::new();
    }
    let bins = ((zmax - zmin) / config.bin_m) as usize + 1;
    let mut counts = vec![0u32; bins];
    let mut sums = vec![0f64; bins];
    for p in points {
        let b = ((p[2] - zmin) / config.bin_m) as usize;
        counts[b.min(bins - 1)] += 1;
        sums[b.min(bins - 1)] += f64::from(p[2]);
    }
    let smooth = |i: usize| -> u32 { (i.saturating_sub(1)..=(i + 1).min(bins - 1)).map(|j| counts[j]).sum() };
    let mut peaks = Vec::new();
    for i in 0..bins {
        let c = smooth(i);
        if (c as usize) < config.min_surface_points {
            continue;
        }
        let window = i.saturating_sub(5)..=(i + 5).min(bins - 1);
        if window.clone().all(|j| smooth(j) < c || (smooth(j) == c && j >= i)) {
            let range = i.saturating_sub(3)..=(i + 3).min(bins - 1);
            let (n, s) = range.fold((0u32, 0f64), |(n, s), j| (n + counts[j], s + sums[j]));
            peaks.push(s / f64::from(n.max(1)));
        }
    }
    let mut surfaces: Vec<Surface> = Vec::new();
    for z in peaks {
        let z32 = z as f32;
        // The band's outline on a 1 cm grid: per lateral column, the
        // nearest (front) cell.
        let (mut xmin, mut xmax, mut ymin, mut ymax, mut n) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY, 0usize);
        for p in points.iter().filter(|p| (p[2] - z32).abs() <= config.band_m) {
            xmin = xmin.min(p[0]);
            xmax = xmax.max(p[0]);
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
            n += 1;
        }
        if n < config.min_surface_points || (xmax - xmin) * (ymax - ymin) < 0.01 {
            continue;
        }
        let columns = ((ymax - ymin) / 0.01) as usize + 1;
        let mut front = vec![f32::INFINITY; columns];
        for p in points.iter().filter(|p| (p[2] - z32).abs() <= config.band_m) {
            let c = (((p[1] - ymin) / 0.01) as usize).min(columns - 1);
            front[c] = front[c].min(p[0]);
        }
        // Object tops show their front faces just below the outline; a
        // board's front edge has only air under it.
        if let Some(below) = surfaces.last() {
            // Between the surface below and 3.5 cm under this plane: a
            // board's own front edge (2 cm thick) stays out of the window.
            let floor = below.height_m as f32 + 0.003;
            let top = if z32 - floor > 0.05 { z32 - 0.035 } else { z32 - 0.012 };
            let mut faced = vec![false; columns];
            for p in points.iter().filter(|p| p[2] >= floor.max(z32 - 0.08) && p[2] <= top && p[1] >= ymin && p[1] <= ymax) {
                let c = (((p[1] - ymin) / 0.01) as usize).min(columns - 1);
                if p[0] >= front[c] - 0.02 && p[0] <= front[c] + 0.005 {
                    faced[c] = true;
                }
            }
            let outlined = front.iter().filter(|f| f.is_finite()).count();
            let with_faces = front.iter().zip(&faced).filter(|(f, k)| f.is_finite() && **k).count();
            if outlined > 0 && with_faces * 2 > outlined {
                continue;
            }
        }
        let frame = Isometry3::from_parts(
            Translation3::new(f64::from(xmin), f64::from(ymax), z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2),
        );
        surfaces.push(Surface { height_m: z, frame, width_m: f64::from(ymax - ymin), depth_m: f64::from(xmax - xmin), points: n });
    }
    surfaces
}

/// The footprint (width, depth) and whether it is round.
fn footprint_of(product: Option<&Product>) -> Option<(f64, f64, bool)> {
    product.map(|p| (p.width_m, p.depth_m, p.shape == Shape::Cylinder || p.shape == Shape::Cone))
}

/// Height map, levels, clusters and their split into objects, for the
/// points above `surface` (and below the next surface up).
fn objects_on(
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
fn cell_bounds(cells: &[usize], nu: usize) -> (usize, usize, usize, usize) {
    cells.iter().fold((usize::MAX, 0, usize::MAX, 0), |(u0, u1, w0, w1), &c| (u0.min(c % nu), u1.max(c % nu), w0.min(c / nu), w1.max(c / nu)))
}

/// Initial centres of the objects in one cluster.
#[allow(clippy::too_many_arguments)]
fn split_cluster(cells: &[usize], tops: &[usize], nu: usize, cell: f64, (fw, fd): (f64, f64), round: bool, footprint_cells: f64, (near, far): (&[f32], &[f32])) -> Vec<(f64, f64)> {
    let centroid = |cs: &[usize]| {
        let n = cs.len() as f64;
        let (su, sw) = cs.iter().fold((0.0, 0.0), |(a, b), &c| (a + (c % nu) as f64, b + (c / nu) as f64));
        ((su / n) * cell + cell / 2.0, (sw / n) * cell + cell / 2.0)
    };
    let estimate = (cells.len() as f64 / footprint_cells).round().max(1.0) as usize;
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
        let front = median(line_cells(first).map(|c| near[c]).collect())?;
        let back = median(line_cells(last).map(|c| far[c]).collect())?;
        (back > front).then_some((front - wmin as f64 * cell, back - wmin as f64 * cell))
    });
    let mut centres: Vec<(f64, f64)> = Vec::new();
    for cw in line_lattice(&per_row, fullest, cell, fd, edges) {
        let cw = wmin as f64 * cell + cw;
        // The row's core (its middle half) has no cells of the next row.
        let half = fd / 4.0;
        let core = |w: usize| (w as f64 * cell + cell / 2.0 - cw).abs() <= half;
        let band_rows = (wmin..=wmax).filter(|&w| core(w)).count();
        let mut per_column = vec![0usize; umax - umin + 1];
        for &c in cells.iter().filter(|&&c| core(c / nu)) {
            per_column[c % nu - umin] += 1;
        }
        centres.extend(line_lattice(&per_column, band_rows.max(1), cell, fw, None).into_iter().map(|cu| (umin as f64 * cell + cu, cw)));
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
    if seeds.is_empty() {
        vec![centroid(cells)]
    } else {
        seeds
    }
}

/// Centres (from the start of line 0) of items of `size` along a line of
/// `cell`-wide places, each with `counts` cells of `full` across; a place
/// is filled from a third full, and the end places count by how full they
/// are, for an extent finer than a cell. n items over the
/// filled extent E sit at a pitch of (E − size) / (n − 1), which holds for
/// touching, spaced and overlapping (interleaved) neighbours alike; n is the
/// fewest items whose footprints (give or take 1.5 cells of noise) explain
/// 90 % of the filled places (fewer leave filled places between them; more
/// would only overlap further). Measured `edges` (the depth axis, seen from
/// the front) replace the cell estimate of the extent, and a lattice
/// shorter than one item is then the front of an item whose back the
/// camera cannot see: it is placed from the front edge.
fn line_lattice(counts: &[usize], full: usize, cell: f64, size: f64, edges: Option<(f64, f64)>) -> Vec<f64> {
    let filled: Vec<bool> = counts.iter().map(|&n| n >= full.div_ceil(3)).collect();
    let (Some(first), Some(last)) = (filled.iter().position(|&f| f), filled.iter().rposition(|&f| f)) else { return Vec::new() };
    let fraction = |i: usize| (counts[i] as f64 / full.max(1) as f64).min(1.0);
    let (start, end) = edges.unwrap_or(((first as f64 + 1.0 - fraction(first)) * cell, (last as f64 + fraction(last)) * cell));
    let extent = end - start;
    let front_anchored = edges.is_some();
    let occupied: Vec<f64> = (first..=last).filter(|&i| filled[i]).map(|i| i as f64 * cell + cell / 2.0).collect();
    let most = ((extent / (0.4 * size)).ceil() as usize).max(1) + 1;
    let lattice = |n: usize| -> Vec<f64> {
        let pitch = if n > 1 { (extent - size).max(0.0) / (n - 1) as f64 } else { 0.0 };
        let first = if front_anchored { size / 2.0 } else { size.min(extent) / 2.0 };
        (0..n).map(|i| start + first + pitch * i as f64).collect()
    };
    for n in 1..most {
        let centres = lattice(n);
        let explained = occupied.iter().filter(|&&x| centres.iter().any(|c| (x - c).abs() <= size / 2.0 + 1.5 * cell)).count();
        if explained as f64 >= 0.9 * occupied.len() as f64 {
            return centres;
        }
    }
    lattice(most)
}

/// Centres of `count` touching discs of radius `radius` in a cluster.
/// The cluster's outline is made of arcs of the outer discs: each outline
/// cell votes for the places `radius` away (a Hough transform with the
/// known radius), and the best-voted places at least 1.6 radii apart are the
/// outer discs' centres. Discs inside the cluster (nested cans are
/// surrounded by their neighbours, and their tops merge into one flat blob)
/// take the places deep inside the cluster farthest from every centre found.
fn disc_centres(cells: &[usize], nu: usize, cell: f64, radius: f64, count: usize) -> Vec<(f64, f64)> {
    let (umin, umax, wmin, wmax) = cell_bounds(cells, nu);
    let (bw, bh) = (umax - umin + 3, wmax - wmin + 3);
    let mut inside = vec![false; bw * bh];
    for &c in cells {
        inside[(c / nu - wmin + 1) * bw + (c % nu - umin + 1)] = true;
    }
    // Chamfer (3-4) distance to the outline.
    const FAR: u32 = u32::MAX / 4;
    let mut d: Vec<u32> = inside.iter().map(|&i| if i { FAR } else { 0 }).collect();
    for y in 1..bh - 1 {
        for x in 1..bw - 1 {
            let i = y * bw + x;
            if d[i] > 0 {
                d[i] = d[i].min(d[i - 1] + 3).min(d[i - bw] + 3).min(d[i - bw - 1] + 4).min(d[i - bw + 1] + 4);
            }
        }
    }
    for y in (1..bh - 1).rev() {
        for x in (1..bw - 1).rev() {
            let i = y * bw + x;
            if d[i] > 0 {
                d[i] = d[i].min(d[i + 1] + 3).min(d[i + bw] + 3).min(d[i + bw + 1] + 4).min(d[i + bw - 1] + 4);
            }
        }
    }
    let r = radius / cell;
    let deep = |i: usize| f64::from(d[i]) / 3.0 >= 0.6 * r;
    // Hough votes of the outline cells.
    let reach = r.ceil() as i64 + 1;
    let ring: Vec<(i64, i64)> = (-reach..=reach)
        .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| (((dx * dx + dy * dy) as f64).sqrt() - r).abs() <= 0.5)
        .collect();
    let mut votes = vec![0u32; bw * bh];
    for y in 1..bh - 1 {
        for x in 1..bw - 1 {
            let i = y * bw + x;
            let outline = inside[i] && (!inside[i - 1] || !inside[i + 1] || !inside[i - bw] || !inside[i + bw]);
            if !outline {
                continue;
            }
            for &(dx, dy) in &ring {
                let (tx, ty) = (x as i64 + dx, y as i64 + dy);
                if tx >= 0 && ty >= 0 && (tx as usize) < bw && (ty as usize) < bh {
                    votes[ty as usize * bw + tx as usize] += 1;
                }
            }
        }
    }
    let min_apart = 1.6 * r;
    let apart = |picked: &[(f64, f64)], x: f64, y: f64| picked.iter().map(|(px, py)| (px - x).hypot(py - y)).fold(f64::INFINITY, f64::min);
    let mut candidates: Vec<usize> = (0..d.len()).filter(|&i| inside[i] && deep(i)).collect();
    candidates.sort_by(|&a, &b| votes[b].cmp(&votes[a]).then(d[b].cmp(&d[a])).then(a.cmp(&b)));
    // An outer disc shows at least a fifth of its circumference.
    let enough = (0.2 * ring.len() as f64) as u32;
    let mut picked: Vec<(f64, f64)> = Vec::new();
    for &i in &candidates {
        if picked.len() >= count || votes[i] < enough {
            break;
        }
        let (x, y) = ((i % bw) as f64, (i / bw) as f64);
        if apart(&picked, x, y) >= min_apart {
            picked.push((x, y));
        }
    }
    while picked.len() < count {
        let best = candidates
            .iter()
            .map(|&i| (i, apart(&picked, (i % bw) as f64, (i / bw) as f64)))
            .filter(|&(_, a)| a >= min_apart)
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
        match best {
            Some((i, _)) => picked.push(((i % bw) as f64, (i / bw) as f64)),
            None => break,
        }
    }
    picked.into_iter().map(|(x, y)| ((x - 1.0 + umin as f64) * cell + cell / 2.0, (y - 1.0 + wmin as f64) * cell + cell / 2.0)).collect()
}

/// Fits discs of the known `radius` to the top cells: each centre moves
/// to the mean of the top cells within `radius` of it (a flat-kernel mean
/// shift), which settles on a disc's centre when its neighbours' tops lie
/// outside the window, as touching or nested discs' do.
fn disc_mean_shift(tops: &[usize], mut seeds: Vec<(f64, f64)>, centre: &dyn Fn(usize) -> (f64, f64), radius: f64) -> Vec<(f64, f64)> {
    let r2 = radius * radius;
    for s in seeds.iter_mut() {
        for _ in 0..12 {
            let (mut su, mut sw, mut n) = (0.0, 0.0, 0usize);
            for &c in tops {
                let (u, w) = centre(c);
                if (u - s.0).powi(2) + (w - s.1).powi(2) <= r2 {
                    su += u;
                    sw += w;
                    n += 1;
                }
            }
            if n == 0 {
                break;
            }
            let next = (su / n as f64, sw / n as f64);
            let moved = (next.0 - s.0).hypot(next.1 - s.1);
            *s = next;
            if moved < 1e-4 {
                break;
            }
        }
    }
    seeds
}

/// Moves each disc in depth to fit its visible front face: the camera's
/// depth noise smears a top towards the camera, so its mean shift leans
/// forward; the face's points (their mean depth per cell) lie on the
/// circle, and each face cell near the disc's front gives its centre's
/// depth. Discs whose front is hidden (behind another row) keep theirs.
fn discs_from_front_faces(mut seeds: Vec<(f64, f64)>, cells: &[usize], near: &[f32], face_n: &[u32], nu: usize, cell: f64, radius: f64) -> Vec<(f64, f64)> {
    let before = seeds.clone();
    for (k, s) in seeds.iter_mut().enumerate() {
        let mut estimates: Vec<f64> = cells
            .iter()
            .filter(|&&c| face_n[c] >= 3)
            .filter_map(|&c| {
                let u = (c % nu) as f64 * cell + cell / 2.0;
                let w = f64::from(near[c]);
                let du = u - s.0;
                // The front half of the circle, away from its sides (where
                // depth changes fast with u), and this disc's own.
                if du.abs() > radius * 0.6 || w > s.1 {
                    return None;
                }
                let nearest = before.iter().enumerate().min_by(|a, b| ((a.1 .0 - u).hypot(a.1 .1 - w)).total_cmp(&(b.1 .0 - u).hypot(b.1 .1 - w))).map(|(i, _)| i);
                (nearest == Some(k)).then(|| w + (radius * radius - du * du).sqrt())
            })
            .collect();
        if estimates.len() < 3 {
            continue;
        }
        estimates.sort_by(f64::total_cmp);
        let w = estimates[estimates.len() / 2];
        // A face far from the top's estimate is another object's.
        if (w - s.1).abs() < 0.006 {
            s.1 = w;
        }
    }
    seeds
}

/// Lloyd steps: each cell goes to its nearest centre (if within
/// `reach`), each centre moves to the mean of its cells.
fn refine(cells: &[usize], mut seeds: Vec<(f64, f64)>, centre: &dyn Fn(usize) -> (f64, f64), reach: f64) -> Vec<(f64, f64)> {
    for _ in 0..3 {
        let mut sums = vec![(0.0, 0.0, 0usize); seeds.len()];
        for &c in cells {
            let (u, w) = centre(c);
            let (best, d2) = seeds
                .iter()
                .enumerate()
                .map(|(i, s)| (i, (s.0 - u).powi(2) + (s.1 - w).powi(2)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("at least one seed");
            if d2 <= reach * reach {
                sums[best].0 += u;
                sums[best].1 += w;
                sums[best].2 += 1;
            }
        }
        for (s, (su, sw, n)) in seeds.iter_mut().zip(sums) {
            if n > 0 {
                *s = (su / n as f64, sw / n as f64);
            }
        }
    }
    seeds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::bench::task_frame;
    use crate::sim::camera::DepthCamera;
    use crate::sim::scene::{arrangement_scene, Scene, ShelfUnit};
    use crate::tasks::{table_ii, task_shelf};
    use nalgebra::Point3;
    use protocol::{Arrangement, Gap, Rows, ShelfGeometry};

    /// Perceives `scene` from the standard viewpoint; returns the found
    /// objects and the scene's true bottom centres (base_link).
    fn perceive_scene(scene: &Scene, product: &Product, look_at: Point3<f64>) -> (Vec<PlacedObject>, Vec<(Point3<f64>, u8)>) {
        let head = crate::fetch::HeadPose::looking_at(look_at.coords, bench::PERCEIVE_TORSO_M);
        let frame = DepthCamera::head_camera(head).capture(scene, 11);
        let found = perceive(&frame.cloud, Some(&frame.camera_in_base), Some(product), &PerceptionConfig::default()).unwrap().objects;
        let truth = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
        (found, truth)
    }

    /// Every true object has one found object within 1 cm at its stack level.
    fn assert_matches(found: &[PlacedObject], truth: &[(Point3<f64>, u8)]) {
        let tolerance_m = 0.01;
        assert_eq!(found.len(), truth.len(), "found {found:?}");
        for (t, stack) in truth {
            let best = found
                .iter()
                .filter(|f| f.stack == *stack)
                .map(|f| ((f.position[0] - t.x).powi(2) + (f.position[1] - t.y).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(best < tolerance_m, "object at {t} (stack {stack}): nearest found {best:.4} m away");
        }
    }

    fn task_case(id: u8) {
        let task = table_ii().into_iter().find(|t| t.id == id).unwrap();
        let (scene, frame) = task_frame(&task, task.items(&task_shelf()), 5);
        let found = perceive(&frame.cloud, Some(&frame.camera_in_base), Some(&task.product), &PerceptionConfig::default()).unwrap().objects;
        let truth: Vec<_> = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
        assert_matches(&found, &truth);
    }

    #[test]
    fn stacked_cans_are_counted_level_by_level() {
        task_case(2); // (2, 2, 2) tin cans: four stacks of two
    }

    #[test]
    fn touching_cylinders_are_split() {
        task_case(3); // (1, 4, 1) tin cans, touching
    }

    /// Off-grid cylinders (rows nested in each other's hollows): the middle
    /// can is surrounded on all sides and its top merges with theirs.
    #[test]
    fn off_grid_touching_cylinders_are_each_found() {
        task_case(6); // tin cans
        task_case(7); // soda cans
    }

    /// Interleaved soft packs: overlapping footprints in staggered rows.
    #[test]
    fn interleaved_bags_are_split_row_by_row() {
        task_case(8);
    }

    /// The camera sees a box's front face, not its back: a lone box is
    /// placed from the face's points, not the centroid of its cells (which
    /// leans forward).
    #[test]
    fn a_lone_box_or_bag_is_placed_from_its_front_face() {
        for id in [4u8, 5, 8] {
            let task = table_ii().into_iter().find(|t| t.id == id).unwrap();
            let slot = task.goal.slots(&task.product, &task_shelf()).unwrap()[0];
            let mut scene = crate::motion::execute::execution_scene(&task_shelf());
            scene.place(&task.product, 0, slot.x, slot.y, 0.0);
            let fetch = crate::sim::fetch::SimulatedFetch::new(scene, task.product.clone());
            let seen = crate::motion::execute::perceive_board(&fetch, &task.product, (0.2, 0.04), 3).unwrap();
            assert_eq!(seen.len(), 1, "task {id}: {seen:?}");
            assert!((seen[0].y - slot.y).abs() < 0.0025, "task {id}: depth {:.4} for {:.4}", seen[0].y, slot.y);
        }
    }

    #[test]
    fn touching_boxes_are_split_by_their_footprint() {
        let product = table_ii().into_iter().find(|t| t.id == 4).unwrap().product;
        let goal = Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap::TOUCHING, ..Arrangement::default() };
        let scene = arrangement_scene(&product, &goal, &task_shelf(), 3, 3).unwrap();
        let centre = scene.unit.shelf_frame(0) * Point3::new(0.29, 0.035, 0.0);
        let (found, truth) = perceive_scene(&scene, &product, centre);
        assert_matches(&found, &truth);
    }

    #[test]
    fn an_empty_shelf_has_a_surface_and_no_objects() {
        let scene = Scene::new(ShelfUnit::gondola(&ShelfGeometry::default(), 1, 0.8, 0.7));
        let product = table_ii()[0].product.clone();
        let centre = scene.unit.shelf_frame(0) * Point3::new(0.3, 0.2, 0.0);
        let head = crate::fetch::HeadPose::looking_at(centre.coords, bench::PERCEIVE_TORSO_M);
        let frame = DepthCamera::head_camera(head).capture(&scene, 1);
        let p = perceive(&frame.cloud, Some(&frame.camera_in_base), Some(&product), &PerceptionConfig::default()).unwrap();
        assert_eq!(p.surfaces.len(), 1);
        assert!((p.surfaces[0].height_m - 0.8).abs() < 0.003, "{}", p.surfaces[0].height_m);
        assert!(p.objects.is_empty(), "{:?}", p.objects);
    }

    #[test]
    fn bad_clouds_are_typed_errors() {
        let config = PerceptionConfig::default();
        let empty = OrganizedCloud { width: 0, height: 0, points: Vec::new() };
        assert_eq!(perceive(&empty, None, None, &config).unwrap_err(), PerceptionError::EmptyCloud);
        let nan = OrganizedCloud { width: 4, height: 1, points: vec![[f32::NAN; 3]; 4] };
        assert_eq!(perceive(&nan, Some(&Isometry3::identity()), None, &config).unwrap_err(), PerceptionError::NoValidPoints);
        assert_eq!(perceive(&nan, None, None, &config).unwrap_err(), PerceptionError::NoValidPoints);
        // A vertical wall only: no horizontal surface.
        let wall: Vec<[f32; 3]> = (0..2000).map(|i| [1.0, (i % 40) as f32 * 0.01, 0.5 + (i / 40) as f32 * 0.01]).collect();
        let wall = OrganizedCloud { width: 2000, height: 1, points: wall };
        assert!(matches!(perceive(&wall, Some(&Isometry3::identity()), None, &config), Err(PerceptionError::NoSurface { .. })));
        // A product bigger than the shelf in view.
        let task = &table_ii()[0];
        let (_, frame) = task_frame(task, 1, 1);
        let huge = Product::new("pallet", Shape::Box, 0.9, 0.9, 0.5).unwrap();
        assert!(matches!(perceive(&frame.cloud, Some(&frame.camera_in_base), Some(&huge), &config), Err(PerceptionError::ProductTooLarge { .. })));
    }

    /// A recorded cloud comes in the camera frame: the support plane (not
    /// the boxes' front faces) is found and turned to the board's edge, so
    /// the layout comes out as on the shelf.
    #[test]
    fn without_a_camera_pose_the_support_plane_is_found() {
        for id in [1u8, 4, 6] {
            let task = table_ii().into_iter().find(|t| t.id == id).unwrap();
            let (scene, frame) = task_frame(&task, task.items(&task_shelf()), 2);
            let p = perceive(&frame.cloud, None, Some(&task.product), &PerceptionConfig::default()).unwrap();
            assert!(p.surfaces[0].height_m.abs() < 0.005, "task {id}: the board is the plane: {}", p.surfaces[0].height_m);
            assert_eq!(p.objects.len(), scene.objects.len(), "task {id}: {:?}", p.objects);
            let pairs = |points: Vec<(f64, f64)>| {
                let mut d: Vec<f64> = points.iter().enumerate().flat_map(|(i, a)| points[i + 1..].iter().map(move |b| (a.0 - b.0).hypot(a.1 - b.1))).collect();
                d.sort_by(f64::total_cmp);
                d
            };
            let found = pairs(p.objects.iter().map(|o| (o.x, o.y)).collect());
            let truth = pairs(scene.objects.iter().map(|o| (o.x, o.y)).collect());
            for (f, t) in found.iter().zip(&truth) {
                assert!((f - t).abs() < 0.01, "task {id}: spacing {f:.4} against {t:.4}");
            }
        }
    }
}
