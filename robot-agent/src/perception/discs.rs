//! Round products: disc centres by a known-radius Hough vote on the
//! cluster's outline, nested discs at the deepest free places, then Lloyd
//! iterations, a mean shift on the tops and the depth of the visible front
//! faces.

use super::height_map::cell_bounds;

/// Centres of `count` touching discs of radius `radius` in a cluster.
/// The cluster's outline is made of arcs of the outer discs: each outline
/// cell votes for the places `radius` away (a Hough transform with the
/// known radius), and the best-voted places at least 1.6 radii apart are the
/// outer discs' centres. Discs inside the cluster (nested cans are
/// surrounded by their neighbours, and their tops merge into one flat blob)
/// take the places deep inside the cluster farthest from every centre found.
pub(super) fn disc_centres(cells: &[usize], nu: usize, cell: f64, radius: f64, count: usize) -> Vec<(f64, f64)> {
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
pub(super) fn disc_mean_shift(tops: &[usize], mut seeds: Vec<(f64, f64)>, centre: &dyn Fn(usize) -> (f64, f64), radius: f64) -> Vec<(f64, f64)> {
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
pub(super) fn discs_from_front_faces(
    mut seeds: Vec<(f64, f64)>,
    cells: &[usize],
    near: &[f32],
    face_n: &[u32],
    nu: usize,
    cell: f64,
    radius: f64,
) -> Vec<(f64, f64)> {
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
                let nearest =
                    before.iter().enumerate().min_by(|a, b| ((a.1 .0 - u).hypot(a.1 .1 - w)).total_cmp(&(b.1 .0 - u).hypot(b.1 .1 - w))).map(|(i, _)| i);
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
pub(super) fn refine(cells: &[usize], mut seeds: Vec<(f64, f64)>, centre: &dyn Fn(usize) -> (f64, f64), reach: f64) -> Vec<(f64, f64)> {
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
