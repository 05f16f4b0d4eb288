//! Horizontal support surfaces: peaks of a height histogram, with object
//! tops told apart from boards by the front faces seen below them.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::{PerceptionConfig, Surface, WorkPoint};

pub(super) fn find_surfaces(points: &[WorkPoint], config: &PerceptionConfig) -> Vec<Surface> {
    let (zmin, zmax) = points.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| (a.min(p.p[2]), b.max(p.p[2])));
    if zmax.partial_cmp(&zmin) != Some(std::cmp::Ordering::Greater) {
        return Vec::new();
    }
    let bins = ((zmax - zmin) / config.bin_m) as usize + 1;
    let mut counts = vec![0u32; bins];
    let mut sums = vec![0f64; bins];
    for p in points {
        let b = ((p.p[2] - zmin) / config.bin_m) as usize;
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
    let mut surfaces: Vec<Surface> = Vec::new();
    for z in peaks {
        let z32 = z as f32;
        // The band's outline on a 1 cm grid: per lateral column, the
        // nearest (front) cell.
        let (mut xmin, mut xmax, mut ymin, mut ymax, mut n) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY, 0usize);
        for p in points.iter().filter(|p| (p.p[2] - z32).abs() <= config.band_m) {
            xmin = xmin.min(p.p[0]);
            xmax = xmax.max(p.p[0]);
            ymin = ymin.min(p.p[1]);
            ymax = ymax.max(p.p[1]);
            n += 1;
        }
        if n < config.min_surface_points || (xmax - xmin) * (ymax - ymin) < 0.01 {
            continue;
        }
        let columns = ((ymax - ymin) / 0.01) as usize + 1;
        let mut front = vec![f32::INFINITY; columns];
        for p in points.iter().filter(|p| (p.p[2] - z32).abs() <= config.band_m) {
            let c = (((p.p[1] - ymin) / 0.01) as usize).min(columns - 1);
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
            for p in points.iter().filter(|p| p.p[2] >= floor.max(z32 - 0.08) && p.p[2] <= top && p.p[1] >= ymin && p.p[1] <= ymax) {
                let c = (((p.p[1] - ymin) / 0.01) as usize).min(columns - 1);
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
        let frame = Isometry3::from_parts(
            Translation3::new(f64::from(xmin), f64::from(ymax), z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2),
        );
        surfaces.push(Surface { height_m: z, frame, width_m: f64::from(ymax - ymin), depth_m: f64::from(xmax - xmin), points: n });
    }
    surfaces
}
