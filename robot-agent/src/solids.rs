//! The world as shapes: what the arm's collision checks test against and
//! what a ray-casting camera renders. A planning scene (the robot's
//! occupancy, [`crate::devices::Occupancy`]) hands the planner a list of
//! [`Solid`]s; the simulator builds the same from its scene.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;
use protocol::{Product, Shape};

/// One solid of the world.
pub struct Solid {
    pub shape: SharedShape,
    /// Pose in `base_link`.
    pub pose: Isometry3<f32>,
    /// The object's index among the world's objects, `None` for the shelf
    /// unit's boards.
    pub object: Option<usize>,
}

impl Clone for Solid {
    fn clone(&self) -> Self {
        Solid { shape: self.shape.clone(), pose: self.pose, object: self.object }
    }
}

/// The collision and rendering shape of a product, centred at its
/// geometric centre with z up.
pub fn product_shape(product: &Product) -> (SharedShape, Isometry3<f32>) {
    let (w, d, h) = (product.width_m as f32, product.depth_m as f32, product.height_m as f32);
    // parry's cylinders and cones have their axis along y: turn them upright.
    let upright = Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::FRAC_PI_2));
    match product.shape {
        Shape::Box => (SharedShape::cuboid(w / 2.0, d / 2.0, h / 2.0), Isometry3::identity()),
        Shape::Cylinder => (SharedShape::cylinder(h / 2.0, w / 2.0), upright),
        Shape::Cone => (SharedShape::cone(h / 2.0, w / 2.0), upright),
        Shape::SquarePyramid => {
            let points = [
                Point3::new(-w / 2.0, -d / 2.0, -h / 2.0),
                Point3::new(w / 2.0, -d / 2.0, -h / 2.0),
                Point3::new(w / 2.0, d / 2.0, -h / 2.0),
                Point3::new(-w / 2.0, d / 2.0, -h / 2.0),
                Point3::new(0.0, 0.0, h / 2.0),
            ];
            (SharedShape::convex_hull(&points).expect("a pyramid is convex"), Isometry3::identity())
        }
        Shape::SoftPack => {
            // A bag: a box with rounded edges (a quarter of its thinnest side).
            let r = (w.min(d).min(h) / 4.0).min(0.02);
            (SharedShape::round_cuboid(w / 2.0 - r, d / 2.0 - r, h / 2.0 - r, r), Isometry3::identity())
        }
    }
}

pub fn to_f32(iso: &Isometry3<f64>) -> Isometry3<f32> {
    iso.cast::<f32>()
}
