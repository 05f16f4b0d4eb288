//! The colours the simulated camera sees: each product painted with its
//! catalogue look (`robot_agent::perception::looks`), its label on the
//! label face, the rest of the package in its body colour; boards and
//! fixtures grey. A face is shaded by how squarely it faces the camera, and
//! each pixel carries a little sensor noise, so a label is told by its hue,
//! not by an exact value.

use nalgebra::{Point3, Vector3};
use protocol::Product;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::scene::Scene;
use robot_agent::perception::looks::{look_of, LabelFace};
use robot_agent::solids::Solid;

/// Boards, fixtures and the floor.
const SHELF_GREY: [u8; 3] = [175, 175, 170];

/// The colour of a point of `solid` at `point` with outward `normal`, both
/// in `base_link`, seen along `ray` (unit).
pub fn colour_at(scene: &Scene, solid: &Solid, point: Point3<f32>, normal: Vector3<f32>, ray: Vector3<f32>, rng: &mut ChaCha8Rng) -> [u8; 3] {
    let base = match solid.object.and_then(|i| scene.objects.get(i)) {
        Some(object) => {
            let centre = (scene.unit.shelf_frame(object.board) * object.centre_in_shelf()).cast::<f32>();
            let local_normal = centre.inverse_transform_vector(&normal);
            let local_point = centre.inverse_transform_point(&point);
            product_colour(&object.product, local_point, local_normal)
        }
        None => SHELF_GREY,
    };
    let shade = 0.45 + 0.55 * (-ray.dot(&normal)).clamp(0.0, 1.0);
    base.map(|c| (f32::from(c) * shade + rng.random_range(-6.0f32..6.0)).clamp(0.0, 255.0) as u8)
}

/// A product's colour at a point of its own frame (centre at the origin,
/// label towards −y at yaw 0). Parts outside the body (a handle) are body
/// coloured.
fn product_colour(product: &Product, p: Point3<f32>, n: Vector3<f32>) -> [u8; 3] {
    let Some(look) = look_of(product) else {
        return unlabelled(product);
    };
    let (w, d, h) = (product.width_m as f32, product.depth_m as f32, product.height_m as f32);
    let on_body = p.x.abs() <= w / 2.0 + 0.002 && p.y.abs() <= d / 2.0 + 0.002 && p.z.abs() <= h / 2.0 + 0.002;
    let label = on_body
        && match look.face {
            // Rounded bags turn their front face over its edges: the
            // front is where the surface faces more forwards than sideways.
            LabelFace::Front => n.y < -0.6,
            LabelFace::WrapAround => n.z.abs() < 0.5 && p.z.abs() < h * 0.4,
        };
    if label {
        look.label
    } else {
        look.body
    }
}

/// A product outside the catalogue: one colour of its name, everywhere.
fn unlabelled(product: &Product) -> [u8; 3] {
    let hash = product.name.bytes().fold(0x811c_9dc5u32, |h, b| (h ^ u32::from(b)).wrapping_mul(0x0100_0193));
    [90 + (hash & 0x7f) as u8, 90 + ((hash >> 8) & 0x7f) as u8, 90 + ((hash >> 16) & 0x7f) as u8]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_shows_its_label_on_its_front_face_only() {
        let cereal = protocol::product::table_ii_products().into_iter().find(|p| p.name == "cereal box").unwrap();
        let look = look_of(&cereal).unwrap();
        let front = product_colour(&cereal, Point3::new(0.0, -0.035, 0.0), -Vector3::y());
        let back = product_colour(&cereal, Point3::new(0.0, 0.035, 0.0), Vector3::y());
        let top = product_colour(&cereal, Point3::new(0.0, 0.0, 0.14), Vector3::z());
        assert_eq!((front, back, top), (look.label, look.body, look.body));
    }
}
