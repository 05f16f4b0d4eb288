//! Horizontal support surfaces: peaks of a height histogram, with object
//! tops told apart from boards by the front faces seen below them.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::{PerceptionConfig, Surface, WorkPoint};

/// The points' height histogram: its lowest height, its bin counts, and
/// the mean height of each peak.
struct Histogram {
    zmin: f32,
    counts: Vec<u32>,
    peaks: Vec<f64>,
}

impl Histogram {
    fn of(points: &[WorkPoint], config: &PerceptionConfig) -> Option<Self> {
        let (zmin, zmax) = points.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| (a.min(p.p[2]), b.max(p.p[2])));
        if zmax.partial_cmp(&zmin) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let per_bin = 1.0 / config.bin_m;
        let bins = bin_of(zmax, zmin, per_bin) + 1;
        let mut counts = vec![0u32; bins];
        let mut sums = vec![0f64; bins];
        for p in points {
            let b = bin_of(p.p[2], zmin, per_bin);
            counts[b.min(bins - 1)] += 1;
            sums[b.min(bins - 1)] += f64::from(p.p[2]);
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
        Some(Histogram { zmin, counts, peaks })
    }
}

/// The workspace's points sorted by height (in 2 mm bins), so a band of
/// heights is one slice of them.
pub(super) struct ByHeight {
    pub points: Vec<WorkPoint>,
    zmin: f32,
    /// `1 / bin_m`.
    per_bin: f32,
    /// Where each bin's points start; one past the end last.
    starts: Vec<usize>,
}

impl ByHeight {
    /// The points whose height may lie in [lo, hi] (callers still test it).
    pub fn range(&self, lo: f32, hi: f32) -> std::ops::Range<usize> {
        let bins = self.starts.len() - 1;
        if hi < lo || bins == 0 {
            return 0..if bins == 0 { self.points.len() } else { 0 };
        }
        let bin = |z: f32| bin_of(z, self.zmin, self.per_bin).min(bins - 1);
        self.starts[bin(lo)]..self.starts[bin(hi) + 1]
    }
}

/// The horizontal surfaces among `points`, lowest first, and the points
/// sorted by height.
pub(super) fn find_surfaces(points: Vec<WorkPoint>, config: &PerceptionConfig) -> (Vec<Surface>, ByHeight) {
    let Some(Histogram { zmin, counts, peaks }) = Histogram::of(&points, config) else {
        return (Vec::new(), ByHeight { points, zmin: 0.0, per_bin: 1.0 / config.bin_m, starts: vec![0] });
    };
    let bins = counts.len();
    // The points sorted by bin, so each peak visits only its band.
    let mut starts = vec![0usize; bins + 1];
    for (b, c) in counts.iter().enumerate() {
        starts[b + 1] = starts[b] + *c as usize;
    }
    let mut fill = starts.clone();
    let mut sorted = vec![WorkPoint { p: [0.0; 3], at_edge: false, coloured: false, rgb: [0; 3] }; points.len()];
    for p in &points {
        let b = bin_of(p.p[2], zmin, 1.0 / config.bin_m).min(bins - 1);
        sorted[fill[b]] = *p;
        fill[b] += 1;
    }
    let by_height = ByHeight { points: sorted, zmin, per_bin: 1.0 / config.bin_m, starts };
    let between = |lo: f32, hi: f32| -> &[WorkPoint] { &by_height.points[by_height.range(lo, hi)] };
    let mut surfaces: Vec<Surface> = Vec::new();
    for z in peaks {
        let z32 = z as f32;
        let band = between(z32 - config.band_m, z32 + config.band_m);
        let Some((xmin, xmax, ymin, ymax, n)) = extent(band, z32, config.band_m) else { continue };
        if n < config.min_surface_points || (xmax - xmin) * (ymax - ymin) < 0.01 {
            continue;
        }
        // The band's outline on a 1 cm grid: per lateral column, the
        // nearest (front) cell.
        let columns = ((ymax - ymin) / 0.01) as usize + 1;
        let mut front = vec![f32::INFINITY; columns];
        for p in band.iter().filter(|p| (p.p[2] - z32).abs() <= config.band_m) {
            let c = (((p.p[1] - ymin) * 100.0) as usize).min(columns - 1);
            front[c] = front[c].min(p.p[0]);
        }
        // Object tops show their front faces just below the outline; a
        // board's front edge has only air under it.
        if let Some(below) = surfaces.last() {
            // Between the surface below and 3.5 cm under this plane: a
            // board's own front edge (2 cm thick) stays out of the window.
            let floor = below.height_m as f32 + 0.003;
            let top = if z32 - floor > 0.05 { z32 - 0.035 } else { z32 - 0.012 };
            let mut faced = vec![false; columns];
            for p in between(floor.max(z32 - 0.08), top).iter().filter(|p| p.p[2] >= floor.max(z32 - 0.08) && p.p[2] <= top && p.p[1] >= ymin && p.p[1] <= ymax)
            {
                let c = (((p.p[1] - ymin) * 100.0) as usize).min(columns - 1);
                if p.p[0] >= front[c] - 0.02 && p.p[0] <= front[c] + 0.005 {
                    faced[c] = true;
                }
            }
            let outlined = front.iter().filter(|f| f.is_finite()).count();
            let with_faces = front.iter().zip(&faced).filter(|(f, k)| f.is_finite() && **k).count();
            if outlined > 0 && with_faces * 2 > outlined {
                continue;
            }
        }
        // The surface itself is the largest connected part of the band: a
        // neighbouring bay's board at the same height, or a cart's side
        // crossing the band, is not part of it.
        let (xmin, xmax, ymin, ymax, n) = largest_part(band, z32, config.band_m, (xmin, xmax, ymin, ymax, n));
        if n < config.min_surface_points {
            continue;
        }
        let frame = Isometry3::from_parts(
            Translation3::new(f64::from(xmin), f64::from(ymax), z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2),
        );
        surfaces.push(Surface { height_m: z, frame, width_m: f64::from(ymax - ymin), depth_m: f64::from(xmax - xmin), points: n });
    }
    (surfaces, by_height)
}

/// The histogram bin of height `z` (one formula for the histogram, the
/// sort and the bands, so a band's slice holds every point in it; a
/// product by the inverse, as a division per point was a hot spot).
fn bin_of(z: f32, zmin: f32, per_bin: f32) -> usize {
    ((z - zmin) * per_bin).max(0.0) as usize
}

/// A bounding box (x min, x max, y min, y max) and its point count.
type Extent = (f32, f32, f32, f32, usize);

/// The extent of the band `z ± band`.
fn extent(points: &[WorkPoint], z: f32, band: f32) -> Option<Extent> {
    let (mut x0, mut x1, mut y0, mut y1, mut all) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY, 0usize);
    for p in points.iter().filter(|p| (p.p[2] - z).abs() <= band) {
        (x0, x1, y0, y1) = (x0.min(p.p[0]), x1.max(p.p[0]), y0.min(p.p[1]), y1.max(p.p[1]));
        all += 1;
    }
    (x1 >= x0).then_some((x0, x1, y0, y1, all))
}

/// The extent of the largest 8-connected part of the band (whose whole
/// extent is `whole`) on a 1 cm grid.
fn largest_part(points: &[WorkPoint], z: f32, band: f32, whole: Extent) -> Extent {
    const CELL: f32 = 0.01;
    const PER_CELL: f32 = 1.0 / CELL;
    let in_band = |p: &&WorkPoint| (p.p[2] - z).abs() <= band;
    let (x0, x1, y0, y1, _) = whole;
    let (nx, ny) = (((x1 - x0) / CELL) as usize + 1, ((y1 - y0) / CELL) as usize + 1);
    let cell_of = |p: &WorkPoint| (((p.p[0] - x0) * PER_CELL) as usize).min(nx - 1) * ny + (((p.p[1] - y0) * PER_CELL) as usize).min(ny - 1);
    let mut count = vec![0u32; nx * ny];
    for p in points.iter().filter(in_band) {
        count[cell_of(p)] += 1;
    }
    let mut label = vec![u32::MAX; nx * ny];
    let mut best: Option<(u32, usize)> = None;
    let mut stack = Vec::new();
    let mut next = 0u32;
    for start in 0..count.len() {
        if count[start] == 0 || label[start] != u32::MAX {
            continue;
        }
        let mut total = 0usize;
        label[start] = next;
        stack.push(start);
        while let Some(c) = stack.pop() {
            total += count[c] as usize;
            let (cx, cy) = ((c / ny) as i64, (c % ny) as i64);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let (x, y) = (cx + dx, cy + dy);
                    if x < 0 || y < 0 || x >= nx as i64 || y >= ny as i64 {
                        continue;
                    }
                    let n = x as usize * ny + y as usize;
                    if count[n] > 0 && label[n] == u32::MAX {
                        label[n] = next;
                        stack.push(n);
                    }
                }
            }
        }
        if best.is_none_or(|(_, t)| total > t) {
            best = Some((next, total));
        }
        next += 1;
    }
    let Some((id, n)) = best else { return whole };
    let (mut a0, mut a1, mut b0, mut b1) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
    for p in points.iter().filter(in_band).filter(|p| label[cell_of(p)] == id) {
        (a0, a1, b0, b1) = (a0.min(p.p[0]), a1.max(p.p[0]), b0.min(p.p[1]), b1.max(p.p[1]));
    }
    (a0, a1, b0, b1, n)
}
