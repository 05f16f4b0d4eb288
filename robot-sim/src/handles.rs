//! Products with a handle: mugs, jugs and handled bottles, with their real
//! dimensions. A handle is a loop on the body's side (a bar joined to the
//! body at two heights), thin enough that a depth camera loses its joins
//! and sees it apart from the body: the case perception must count as one
//! object, not two.
//!
//! The product's footprint (what goal inference and the gripper use) is
//! the body's; the handle sticks out beside it.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;
use protocol::{Product, Shape};
use serde::{Deserialize, Serialize};

/// A handle on a product's side, in the product's frame (bottom centre,
/// x along its width, y along its depth, z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Handle {
    /// Which side it stands on: the angle of its direction from the
    /// product's x axis (0: to the right, along the board).
    pub side_rad: f64,
    /// From the body's surface to the bar's outer face.
    pub reach_m: f64,
    /// Heights of the lower and the upper join.
    pub bottom_m: f64,
    pub top_m: f64,
    /// The bar's and the joins' cross-section: thickness (radial) and
    /// width (tangential).
    pub thickness_m: f64,
    pub width_m: f64,
}

impl Handle {
    /// Whether the numbers make a handle on `product`: finite, the bar
    /// outside the body and the joins within its height.
    pub fn check(&self, product: &Product) -> Result<(), String> {
        let values = [self.side_rad, self.reach_m, self.bottom_m, self.top_m, self.thickness_m, self.width_m];
        if !values.iter().all(|v| v.is_finite()) {
            return Err("a handle's sizes must be finite".into());
        }
        if !(0.002..=0.05).contains(&self.thickness_m) || !(0.002..=0.1).contains(&self.width_m) {
            return Err(format!("a handle {:.3} m thick and {:.3} m wide is no handle", self.thickness_m, self.width_m));
        }
        if self.reach_m <= self.thickness_m || self.reach_m > 0.15 {
            return Err(format!("a handle reaching {:.3} m from the body is no handle", self.reach_m));
        }
        if self.bottom_m < 0.0 || self.top_m <= self.bottom_m + self.thickness_m || self.top_m > product.height_m {
            return Err(format!("the handle's joins ({:.3}–{:.3} m) lie outside the product's height", self.bottom_m, self.top_m));
        }
        Ok(())
    }

    /// The body's half extent along the handle's direction.
    fn body_radius(&self, product: &Product) -> f64 {
        let (c, s) = (self.side_rad.cos().abs(), self.side_rad.sin().abs());
        if product.shape.round() {
            product.width_m / 2.0
        } else {
            // The box's face the direction meets first.
            (product.width_m / 2.0 / c.max(1e-9)).min(product.depth_m / 2.0 / s.max(1e-9))
        }
    }

    /// The handle as three cuboids (bar, lower join, upper join), posed in
    /// the frame of the product's centre (mid-height), z up.
    pub fn solids(&self, product: &Product) -> Vec<(SharedShape, Isometry3<f32>)> {
        let r = self.body_radius(product);
        let half_t = self.thickness_m / 2.0;
        let half_w = self.width_m / 2.0;
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.side_rad);
        let at = |radial: f64, z: f64| Isometry3::from_parts(Translation3::from(turn * Vector3::new(radial, 0.0, z - product.height_m / 2.0)), turn);
        let bar_centre = r + self.reach_m - half_t;
        let bar = (
            SharedShape::cuboid(half_t as f32, half_w as f32, ((self.top_m - self.bottom_m) / 2.0) as f32),
            at(bar_centre, (self.top_m + self.bottom_m) / 2.0),
        );
        // The joins run from 2 mm inside the body to the bar.
        let join_half = (self.reach_m - self.thickness_m + 0.002) / 2.0;
        let join_centre = r - 0.002 + join_half;
        let join = |z: f64| (SharedShape::cuboid(join_half as f32, half_w as f32, half_t as f32), at(join_centre, z));
        [bar, join(self.bottom_m + half_t), join(self.top_m - half_t)].into_iter().map(|(shape, pose)| (shape, pose.cast::<f32>())).collect()
    }
}

/// The handled products of the simulator's store, with their handles: a
/// mug, a water jug and a bottle of detergent.
pub fn handled_products() -> Vec<(Product, Handle)> {
    let handle = |reach_m, bottom_m, top_m, thickness_m, width_m| Handle { side_rad: 0.0, reach_m, bottom_m, top_m, thickness_m, width_m };
    let product = |name: &str, shape, w, d, h| Product { name: name.to_string(), shape, width_m: w, depth_m: d, height_m: h };
    vec![
        // A 300 ml mug: 8.2 cm across, 9.5 cm tall, its handle 3.2 cm out.
        (product("mug", Shape::Cylinder, 0.082, 0.082, 0.095), handle(0.032, 0.018, 0.082, 0.008, 0.012)),
        // A 1.5 l water jug: 11 cm across, 23 cm tall.
        (product("water jug", Shape::Cylinder, 0.11, 0.11, 0.23), handle(0.04, 0.07, 0.2, 0.012, 0.02)),
        // A 1.5 l detergent bottle, its handle moulded at the top of a side.
        (product("detergent bottle", Shape::Box, 0.14, 0.08, 0.26), handle(0.035, 0.15, 0.245, 0.012, 0.025)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_catalogue_s_handles_fit_their_products() {
        for (product, handle) in handled_products() {
            protocol::Validate::validate(&product).unwrap();
            handle.check(&product).unwrap_or_else(|e| panic!("{}: {e}", product.name));
            assert_eq!(handle.solids(&product).len(), 3);
        }
        let (mug, handle) = handled_products().remove(0);
        assert!(Handle { top_m: 0.2, ..handle }.check(&mug).is_err(), "a join above the mug");
        assert!(Handle { reach_m: f64::NAN, ..handle }.check(&mug).is_err());
    }

    #[test]
    fn the_bar_stands_out_beside_the_body() {
        let (mug, handle) = handled_products().remove(0);
        let solids = handle.solids(&mug);
        let aabb = solids[0].0.compute_aabb(&solids[0].1);
        // Out to the body's radius plus the reach, on the +x side.
        assert!((f64::from(aabb.maxs.x) - (0.041 + 0.032)).abs() < 1e-6, "{aabb:?}");
        assert!(f64::from(aabb.mins.x) > 0.041);
        assert!((f64::from(aabb.mins.z) - (0.018 - 0.0475)).abs() < 1e-6);
    }
}
