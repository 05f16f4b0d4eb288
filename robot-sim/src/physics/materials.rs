//! What each product is made of, as the physics world needs it: mass,
//! friction against the board and the gripper's pads, restitution, and how
//! soft it is. Each figure says where it comes from; where a product is
//! not listed, its shape decides.

use protocol::{Product, Shape};

/// A product's physical properties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub mass_kg: f64,
    /// Coulomb friction against a laminated (melamine) shelf board and
    /// other products.
    pub friction: f64,
    /// Friction against the gripper's pads: the grasp holds up to
    /// `2 × pad_friction × grip force`.
    pub pad_friction: f64,
    pub restitution: f64,
    /// Linear and angular damping (1/s): the filling of a soft pack
    /// dissipates motion that a rigid body would keep.
    pub damping: f64,
    /// Rounding of the collider's edges (m): a soft pack's outline yields
    /// at its edges, so it rolls and settles like a bag, not a brick.
    pub rounding_m: f64,
}

/// Melamine-faced chipboard, the usual gondola board, against itself and
/// painted steel: about 0.3–0.4 (engineering tables give 0.3 for steel on
/// laminate, 0.4–0.5 for paperboard on it).
pub const BOARD_FRICTION: f64 = 0.4;

/// The Fetch gripper's force limit per finger: the URDF's finger joints
/// have `effort="60"`, and the drivers send `max_effort: 60`.
pub const GRIP_FORCE_N: f64 = 60.0;

impl Material {
    /// The material of `product`: by its name for the products the system
    /// knows (Table II), else by its shape and size.
    pub fn of(product: &Product) -> Material {
        let volume_l = product.width_m * product.depth_m * product.height_m * 1000.0;
        match product.name.as_str() {
            // A 400 g food can (the issue's ≈ 0.4 kg): tinplate steel on
            // laminate 0.3; rubber pads on steel 0.5; a full can barely
            // bounces.
            "tin can" => Material { mass_kg: 0.4, friction: 0.3, pad_friction: 0.5, restitution: 0.1, damping: 0.0, rounding_m: 0.0 },
            // 355 ml of soda (≈ 1.04 kg/l) and a 15 g aluminium can.
            "soda can" => Material { mass_kg: 0.385, friction: 0.3, pad_friction: 0.5, restitution: 0.1, damping: 0.0, rounding_m: 0.0 },
            // A 375–500 g cereal box (the issue's ≈ 0.5 kg): paperboard on
            // laminate 0.45; the contents absorb impacts.
            "cereal box" => Material { mass_kg: 0.5, friction: 0.45, pad_friction: 0.6, restitution: 0.05, damping: 0.0, rounding_m: 0.0 },
            // A 100 ml tube (≈ 130 g) in its carton (the issue's ≈ 0.15 kg).
            "toothpaste" => Material { mass_kg: 0.15, friction: 0.45, pad_friction: 0.6, restitution: 0.05, damping: 0.0, rounding_m: 0.0 },
            // A 200 g bag of sweets: film on laminate 0.5, no bounce, and
            // soft (see `soft`).
            "candy bag" => soft(0.2),
            _ => match product.shape {
                Shape::SoftPack => soft(0.25 * volume_l),
                // Otherwise the density of packed groceries, about water's.
                _ => Material { mass_kg: volume_l.max(0.01), friction: BOARD_FRICTION, pad_friction: 0.5, restitution: 0.05, damping: 0.0, rounding_m: 0.0 },
            },
        }
    }

    /// The most the gripper's friction holds (N): both pads at the
    /// gripper's force limit.
    pub fn grasp_limit_n(&self) -> f64 {
        2.0 * self.pad_friction * GRIP_FORCE_N
    }
}

/// A soft pack as one compliant body rather than a compound of small ones:
/// the bag's filling moves inside its film, which shows as heavy damping
/// (it settles where it lands, never bouncing or rolling on) and rounded
/// edges 1 cm deep (its outline yields where it meets the board or a
/// neighbour). Bags do not collide with one another: their filling gives
/// way where neighbours press in (interleaved bags overlap by a few
/// centimetres), as a compound of small bodies would, at one body's cost;
/// against boards, other products and the gripper they are solid.
fn soft(mass_kg: f64) -> Material {
    Material { mass_kg, friction: 0.5, pad_friction: 0.7, restitution: 0.0, damping: 4.0, rounding_m: 0.01 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_table_ii_product_has_its_own_material() {
        for product in protocol::product::table_ii_products() {
            let m = Material::of(&product);
            assert!(m.mass_kg > 0.1 && m.mass_kg < 1.0, "{}: {m:?}", product.name);
            // Every product the robot restocks is light enough to hold.
            assert!(m.mass_kg * 9.81 < m.grasp_limit_n(), "{}: {m:?}", product.name);
        }
    }
}
