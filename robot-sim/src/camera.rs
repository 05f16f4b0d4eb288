//! The Fetch head depth camera in simulation: one ray per pixel of the
//! 640 × 480 depth image, cast with parry3d against the scene's solids,
//! with the sensor's range, a depth noise model and missing returns at
//! grazing angles.
//!
//! What the sensor makes of the true depth is [`DepthNoise`] (`sensor`):
//! the clean model (axial σ(z) = 1.2 mm + 1.9 mm · (z − 0.4 m)², the model
//! of Nguyen, Izadi and Lovell (2012) for Kinect-class sensors, and 0.3 %
//! random dropouts) or the structured-light one (shadows, flying pixels,
//! edge dropouts, disparity quantization). A return is missing when the
//! ray meets the surface at more than 80° from its normal.
//!
//! Each return carries the colour of what it hit (`paint`): the products'
//! labels and bodies, registered to the depth pixel as an RGB-D camera's
//! driver registers them.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::query::Ray;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::paint;
use super::scene::Scene;
use robot_agent::devices::Frame;
use robot_agent::fetch::{HeadPose, Intrinsics, DEPTH_RANGE_M};
use robot_agent::perception::cloud::OrganizedCloud;
use robot_agent::solids::Solid;

pub use super::sensor::{DepthNoise, StructuredLight};

/// The head camera at a head pose, rendering by ray casting.
#[derive(Debug, Clone, Copy)]
pub struct RayCastCamera {
    pub intrinsics: Intrinsics,
    pub head: HeadPose,
    pub noise: DepthNoise,
}

impl RayCastCamera {
    pub fn head_camera(head: HeadPose) -> Self {
        RayCastCamera { intrinsics: Intrinsics::head_camera(), head, noise: DepthNoise::default() }
    }

    /// Renders `scene`; `seed` draws the noise.
    pub fn capture(&self, scene: &Scene, seed: u64) -> Frame {
        let pose = self.head.depth_optical_in_base();
        let pose32 = pose.cast::<f32>();
        let solids = scene.solids();
        let k = self.intrinsics;
        // Each solid is tested only by the pixels its bounding box covers.
        let boxes: Vec<Option<(usize, usize, usize, usize)>> = solids.iter().map(|s| pixel_box(s, &pose, &k)).collect();
        let mut candidates: Vec<Vec<u16>> = vec![Vec::new(); k.height];
        for (i, b) in boxes.iter().enumerate() {
            if let Some((_, v0, _, v1)) = b {
                for row in candidates.iter_mut().take(*v1 + 1).skip(*v0) {
                    row.push(i as u16);
                }
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let origin = Point3::from(pose32.translation.vector);
        let (near, far) = (DEPTH_RANGE_M.0 as f32, DEPTH_RANGE_M.1 as f32);
        let cos_max = self.noise.max_incidence_rad.cos() as f32;
        // The true depth image, then what the sensor makes of it.
        let mut depth = vec![f32::NAN; k.width * k.height];
        let mut colours = vec![[0u8; 3]; k.width * k.height];
        // Its own stream, so the depth noise stays what it was.
        let mut colour_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x00c0_1005);
        for v in 0..k.height {
            for u in 0..k.width {
                let local = k.ray(u, v);
                let dir = pose32.rotation * Vector3::new(local.x as f32, local.y as f32, local.z as f32);
                let ray = Ray::new(origin, dir);
                let mut best: Option<(f32, Vector3<f32>, usize)> = None;
                for &i in &candidates[v] {
                    let Some((u0, _, u1, _)) = boxes[i as usize] else { continue };
                    if u < u0 || u > u1 {
                        continue;
                    }
                    let solid = &solids[i as usize];
                    let limit = best.map_or(far * 1.5, |(t, _, _)| t);
                    if let Some((t, normal)) = cast(solid, &ray, limit) {
                        if best.is_none_or(|(b, _, _)| t < b) {
                            best = Some((t, normal, i as usize));
                        }
                    }
                }
                let Some((t, normal, hit)) = best else { continue };
                // Depth along the optical axis, as the sensor measures it.
                let z = t * local.z as f32;
                if (near..=far).contains(&z) && (-dir.dot(&normal)) >= cos_max {
                    depth[v * k.width + u] = z;
                    let unit = dir.normalize();
                    colours[v * k.width + u] = paint::colour_at(scene, &solids[hit], origin + dir * t, normal, unit, &mut colour_rng);
                }
            }
        }
        self.noise.apply(&mut depth, k.width, k.fx, &mut rng);
        let mut points = vec![[f32::NAN; 3]; k.width * k.height];
        for (i, z) in depth.iter().enumerate() {
            if z.is_finite() && (near..=far).contains(z) {
                let local = k.ray(i % k.width, i / k.width);
                let scale = z / local.z as f32;
                points[i] = [local.x as f32 * scale, local.y as f32 * scale, *z];
            }
        }
        Frame { cloud: OrganizedCloud { width: k.width, height: k.height, points, colours }, camera_in_base: pose }
    }
}

/// The first hit of `ray` on `solid` within `limit`: time and normal.
/// Cylinders are intersected in closed form: parry casts rays on them by
/// GJK, whose tolerance puts rim hits millimetres outside the can, enough to
/// bias perceived centres.
fn cast(solid: &Solid, ray: &Ray, limit: f32) -> Option<(f32, Vector3<f32>)> {
    match solid.shape.as_cylinder() {
        Some(c) => cylinder_hit(c.half_height, c.radius, &solid.pose, ray, limit),
        None => solid.shape.cast_ray_and_get_normal(&solid.pose, ray, limit, true).map(|h| (h.time_of_impact, h.normal)),
    }
}

/// A ray against a solid cylinder with its axis along local y.
fn cylinder_hit(half_height: f32, radius: f32, pose: &Isometry3<f32>, ray: &Ray, limit: f32) -> Option<(f32, Vector3<f32>)> {
    let o = pose.inverse_transform_point(&ray.origin);
    let d = pose.inverse_transform_vector(&ray.dir);
    let mut best: Option<(f32, Vector3<f32>)> = None;
    let mut consider = |t: f32, n: Vector3<f32>| {
        if t >= 0.0 && t <= limit && best.is_none_or(|(b, _)| t < b) {
            best = Some((t, n));
        }
    };
    // The side: (o + t d) in x-z at distance `radius`, within the height.
    let a = d.x * d.x + d.z * d.z;
    if a > 1e-12 {
        let b = 2.0 * (o.x * d.x + o.z * d.z);
        let c = o.x * o.x + o.z * o.z - radius * radius;
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / (2.0 * a);
            let p = o + d * t;
            if p.y.abs() <= half_height {
                consider(t, Vector3::new(p.x, 0.0, p.z) / radius);
            }
        }
    }
    // The caps.
    if d.y.abs() > 1e-12 {
        for (y, ny) in [(half_height, 1.0), (-half_height, -1.0)] {
            let t = (y - o.y) / d.y;
            let p = o + d * t;
            if p.x * p.x + p.z * p.z <= radius * radius && d.y * ny < 0.0 {
                consider(t, Vector3::new(0.0, ny, 0.0));
            }
        }
    }
    best.map(|(t, n)| (t, pose.rotation * n))
}

/// The pixel rectangle (u0, v0, u1, v1) that a solid's bounding box
/// projects to, or `None` if it is behind the camera or outside the image.
fn pixel_box(solid: &Solid, camera: &Isometry3<f64>, k: &Intrinsics) -> Option<(usize, usize, usize, usize)> {
    let aabb = solid.shape.compute_aabb(&solid.pose);
    let (lo, hi) = (aabb.mins, aabb.maxs);
    let inverse = camera.inverse();
    let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for i in 0..8 {
        let corner = Point3::new(
            f64::from(if i & 1 == 0 { lo.x } else { hi.x }),
            f64::from(if i & 2 == 0 { lo.y } else { hi.y }),
            f64::from(if i & 4 == 0 { lo.z } else { hi.z }),
        );
        let c = inverse * corner;
        if c.z <= 1e-3 {
            // A corner behind the camera: the box may span the whole view.
            return Some((0, 0, k.width - 1, k.height - 1));
        }
        let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
        u0 = u0.min(u);
        v0 = v0.min(v);
        u1 = u1.max(u);
        v1 = v1.max(v);
    }
    if u1 < 0.0 || v1 < 0.0 || u0 > (k.width - 1) as f64 || v0 > (k.height - 1) as f64 {
        return None;
    }
    let clamp = |x: f64, max: usize| (x.floor().max(0.0) as usize).min(max);
    Some((clamp(u0 - 1.0, k.width - 1), clamp(v0 - 1.0, k.height - 1), clamp(u1 + 1.0, k.width - 1), clamp(v1 + 1.0, k.height - 1)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::ShelfUnit;
    use protocol::{Product, Shape, ShelfGeometry};

    /// Regression: parry's GJK ray cast put rim returns of cans up to 8 mm
    /// outside the cylinder, which shifted every perceived can centre.
    #[test]
    fn cylinder_returns_lie_on_the_can() {
        let can = Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap();
        let mut scene = Scene::new(ShelfUnit::gondola(&ShelfGeometry::default(), 1, 0.8, 0.7));
        scene.place(&can, 0, 0.2, 0.1, 0.0);
        let axis = scene.unit.shelf_frame(0) * Point3::new(0.2, 0.1, 0.0);
        let head = HeadPose::looking_at(axis.coords, 0.38);
        let camera = RayCastCamera { noise: DepthNoise::none(), ..RayCastCamera::head_camera(head) };
        let frame = camera.capture(&scene, 1);
        let on_can: Vec<Point3<f64>> = frame
            .cloud
            .valid()
            .map(|p| frame.camera_in_base * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .filter(|p| p.z > axis.z + 0.005)
            .collect();
        assert!(on_can.len() > 1000, "{} points on the can", on_can.len());
        for p in &on_can {
            let r = (p.x - axis.x).hypot(p.y - axis.y);
            assert!(r <= 0.0375 + 5e-4 && p.z <= axis.z + 0.11 + 5e-4, "a return off the can: r {r:.4}, z {:.4}", p.z - axis.z);
        }
    }
}
