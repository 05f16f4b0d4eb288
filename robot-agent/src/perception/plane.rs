//! The support plane of a frame without a camera pose: the largest plane
//! facing up in the image (RANSAC), turned to face the board's front edge.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{OrganizedCloud, PerceptionError};

/// A frame with z along the dominant support plane's normal (towards the
/// camera), origin on the plane below the camera, x across the board's
/// front edge. The support plane is the largest one (RANSAC, 1 cm) facing
/// up in the image: the camera is assumed to have little roll.
pub(super) fn dominant_plane_frame(cloud: &OrganizedCloud, max_range: f32) -> Result<Isometry3<f64>, PerceptionError> {
    let valid: Vec<Vector3<f64>> =
        cloud.valid().filter(|p| p[2] <= max_range).step_by(7).map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))).collect();
    if valid.len() < 3 {
        return Err(if cloud.valid().next().is_none() { PerceptionError::NoValidPoints } else { PerceptionError::NoSurface { points: valid.len() } });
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
    // A support plane holds a good part of the view; a few points that
    // happen to lie on a plane are not one.
    let Some((_, mut n, mut d)) = best.filter(|(inliers, _, _)| *inliers * 10 >= sample.len()) else {
        return Err(PerceptionError::NoSurface { points: valid.len() });
    };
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
    // (A few thousand plane points place the edge as well as all of them.)
    let stride = (valid.len() / 6000).max(1);
    let on_plane: Vec<(f64, f64)> =
        valid.iter().step_by(stride).map(|p| camera_in_plane * Point3::from(*p)).filter(|p| p.z.abs() < 0.01).map(|p| (p.x, p.y)).collect();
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
