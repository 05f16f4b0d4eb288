//! What a real head camera sees besides the bay it works on: the floor,
//! the neighbouring bays of the gondola, a cart and a carton in the aisle,
//! and a foreign item a shopper left on the board. The realistic sensor's
//! scenes carry it, so perception is measured on frames that are not the
//! simulator's clean world.

use nalgebra::{Isometry3, Point3, Translation3};
use protocol::{Product, Slot};

use super::scene::{Fixture, Scene};

/// The foreign item: a tea carton (10 × 8 × 6 cm), whose height is no
/// whole multiple of any Table II product's (so it is never a product).
pub const FOREIGN_ITEM_M: [f64; 3] = [0.10, 0.08, 0.06];

/// Adds the clutter to `scene`. `slots` (the goal's, on board 0) keep the
/// foreign item clear of the arrangement and of the arm working on it: it
/// stands at the back of the board, 12 cm right of the rightmost slot, or
/// nowhere when the board has no room there.
pub fn add_clutter(scene: &mut Scene, product: &Product, slots: &[Slot]) {
    let unit = scene.unit.clone();
    let rotation = unit.shelf_frame(0).rotation;
    let boxed = |name: &'static str, centre: Point3<f64>, half: [f64; 3]| Fixture {
        name,
        pose: Isometry3::from_parts(Translation3::from(centre.coords), rotation),
        half_extents: half,
    };
    // The floor, in the shelf's axes: 6 × 6 m, 1 cm thick.
    let floor = unit.shelf_frame(0) * Point3::new(unit.width_m / 2.0, 0.0, -unit.board_tops_m[0] - 0.005);
    scene.fixtures.push(boxed("floor", floor, [3.0, 3.0, 0.005]));
    // The neighbouring bays: the same boards, 3 cm away (the gondola's
    // uprights stand at the back, out of the way).
    for board in 0..unit.board_tops_m.len() {
        let frame = unit.shelf_frame(board);
        for side in [-1.0, 1.0] {
            let centre = frame * Point3::new(unit.width_m / 2.0 + side * (unit.width_m + 0.03), unit.depth_m / 2.0, -unit.board_thickness_m / 2.0);
            scene.fixtures.push(boxed("neighbouring bay", centre, [unit.width_m / 2.0, unit.depth_m / 2.0, unit.board_thickness_m / 2.0]));
        }
    }
    // A cart on the left, a carton on the right, in the aisle beside the shelf.
    let cart = unit.shelf_frame(0) * Point3::new(-0.55, -0.25, 0.45 - unit.board_tops_m[0]);
    scene.fixtures.push(boxed("cart", cart, [0.2, 0.15, 0.45]));
    let carton = unit.shelf_frame(0) * Point3::new(unit.width_m + 0.25, -0.25, 0.2 - unit.board_tops_m[0]);
    scene.fixtures.push(boxed("carton", carton, [0.2, 0.15, 0.2]));
    // The foreign item on the board.
    let right = slots.iter().map(|s| s.x + product.width_m.max(product.depth_m) / 2.0).fold(0.0, f64::max);
    let x = right + 0.12 + FOREIGN_ITEM_M[0] / 2.0;
    if x + FOREIGN_ITEM_M[0] / 2.0 <= unit.width_m - 0.02 {
        let centre = unit.shelf_frame(0) * Point3::new(x, unit.depth_m - 0.02 - FOREIGN_ITEM_M[1] / 2.0, FOREIGN_ITEM_M[2] / 2.0);
        scene.fixtures.push(boxed("foreign item", centre, FOREIGN_ITEM_M.map(|v| v / 2.0)));
    }
}

/// The foreign item's bottom centre in `base_link`, when the scene has one.
pub fn foreign_item(scene: &Scene) -> Option<Point3<f64>> {
    scene.fixtures.iter().find(|f| f.name == "foreign item").map(|f| Point3::from(f.pose.translation.vector) - nalgebra::Vector3::z() * f.half_extents[2])
}
