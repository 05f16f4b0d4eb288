//! The physical simulated store shelf: a shelf unit with boards, a pick
//! station, and products as solid parry3d shapes resting on a board or on
//! each other. The same shapes serve ray casting (the depth camera) and
//! collision checks (the simulated arm, and the planning scene that stands
//! in for a real robot's occupancy).
//!
//! Frames: the scene lives in `base_link` of a robot standing in front of
//! the unit. Each board has a *shelf frame* (the protocol's): origin at the
//! front-left corner of the board's top face as the robot sees it, x to the
//! right along the board, y into the shelf, z up.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;

use protocol::{Arrangement, Product, ShelfGeometry};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot_agent::solids::{product_shape, to_f32, Solid};

use super::handles::Handle;

/// A shelf unit: boards of one width and depth stacked at the given
/// heights (top faces, metres above the floor), in front of the robot.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShelfUnit {
    pub width_m: f64,
    pub depth_m: f64,
    pub board_thickness_m: f64,
    /// Height of the lip along each board's front edge (0: none).
    pub lip_m: f64,
    /// Top faces of the boards, lowest first.
    pub board_tops_m: Vec<f64>,
    /// Distance from `base_link` to the boards' front edge, along x.
    pub distance_m: f64,
    /// Shift of the unit's centre to the robot's left (base y).
    pub lateral_m: f64,
}

impl ShelfUnit {
    /// A gondola section of `shelf`'s width and depth with boards every
    /// `shelf.clearance_m` + thickness above a board at `first_top_m`.
    pub fn gondola(shelf: &ShelfGeometry, boards: usize, first_top_m: f64, distance_m: f64) -> Self {
        let thickness = 0.02;
        let board_tops_m = (0..boards).map(|i| first_top_m + i as f64 * (shelf.clearance_m + thickness)).collect();
        ShelfUnit { width_m: shelf.width_m, depth_m: shelf.depth_m, board_thickness_m: thickness, lip_m: 0.0, board_tops_m, distance_m, lateral_m: 0.0 }
    }

    /// The shelf frame of board `board` in `base_link`: x right (base -y),
    /// y into the shelf (base x), z up.
    pub fn shelf_frame(&self, board: usize) -> Isometry3<f64> {
        let origin = Vector3::new(self.distance_m, self.lateral_m + self.width_m / 2.0, self.board_tops_m[board]);
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2);
        Isometry3::from_parts(Translation3::from(origin), rotation)
    }
}

/// A product standing in the scene.
#[derive(Debug, Clone)]
pub struct SceneObject {
    pub product: Product,
    /// The board it stands on (directly or on a stack).
    pub board: usize,
    /// Its bottom centre and yaw in the board's shelf frame.
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub theta: f64,
    /// Stack level (0 on the board).
    pub stack: u8,
    /// Unique in its scene: indices shift when a shopper takes an item.
    pub id: u64,
    /// Its centre's pose in the board's shelf frame when the physics world
    /// left it other than upright (tipped, leaning); `None` when upright,
    /// as the fields above say all.
    pub settled: Option<Isometry3<f64>>,
    /// Its handle, when the product has one (a mug, a jug).
    pub handle: Option<Handle>,
}

impl SceneObject {
    /// How far it leans from upright (rad).
    pub fn tilt_rad(&self) -> f64 {
        self.settled.map_or(0.0, |pose| (pose.rotation * Vector3::z()).z.clamp(-1.0, 1.0).acos())
    }

    /// Its centre's pose in its board's shelf frame.
    pub fn centre_in_shelf(&self) -> Isometry3<f64> {
        self.settled.unwrap_or_else(|| {
            Isometry3::from_parts(
                Translation3::new(self.x, self.y, self.z + self.product.height_m / 2.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.theta),
            )
        })
    }
}

/// Something fixed in the scene that is not the shelf unit or a product:
/// the floor, the neighbouring bays, a cart, a foreign item on the board
/// (see `clutter`). A box, posed in `base_link`.
#[derive(Debug, Clone, PartialEq)]
pub struct Fixture {
    pub name: &'static str,
    pub pose: Isometry3<f64>,
    pub half_extents: [f64; 3],
}

/// The simulated shelf unit, its contents and the pick station.
#[derive(Debug, Clone)]
pub struct Scene {
    pub unit: ShelfUnit,
    pub objects: Vec<SceneObject>,
    pub fixtures: Vec<Fixture>,
    /// Where new items wait, in `base_link` (a table beside the robot).
    pub pick_station: Isometry3<f64>,
    /// The id the next object gets.
    next_id: u64,
}

impl Scene {
    pub fn new(unit: ShelfUnit) -> Self {
        let pick_station = Isometry3::translation(0.1, 0.55, 0.72);
        Scene { unit, objects: Vec::new(), fixtures: Vec::new(), pick_station, next_id: 0 }
    }

    /// An execution scene (the robot's tote as pick station) of `unit`
    /// holding `objects` as they were saved; new objects get later ids.
    pub fn restored(unit: ShelfUnit, objects: Vec<SceneObject>) -> Self {
        let next_id = objects.iter().map(|o| o.id + 1).max().unwrap_or(0);
        Scene { unit, objects, fixtures: Vec::new(), pick_station: robot_agent::fetch::tote_in_base(), next_id }
    }

    /// Places `product` on `board` at (x, y, θ) of its shelf frame, on top
    /// of whatever is there already (it settles onto the highest object
    /// whose footprint contains the point).
    pub fn place(&mut self, product: &Product, board: usize, x: f64, y: f64, theta: f64) -> &SceneObject {
        let below = self
            .objects
            .iter()
            .filter(|o| o.board == board && (o.x - x).abs() < o.product.width_m / 2.0 && (o.y - y).abs() < o.product.depth_m / 2.0)
            .max_by(|a, b| (a.z + a.product.height_m).total_cmp(&(b.z + b.product.height_m)));
        let (z, stack) = match below {
            Some(o) => (o.z + o.product.height_m, o.stack + 1),
            None => (0.0, 0),
        };
        let id = self.next_id;
        self.next_id += 1;
        self.objects.push(SceneObject { product: product.clone(), board, x, y, z, theta, stack, id, settled: None, handle: None });
        self.objects.last().expect("just pushed")
    }

    /// Places a product with a handle, as [`Scene::place`].
    pub fn place_handled(&mut self, product: &Product, handle: Handle, board: usize, x: f64, y: f64, theta: f64) -> &SceneObject {
        self.place(product, board, x, y, theta);
        let placed = self.objects.last_mut().expect("just placed");
        placed.handle = Some(handle);
        placed
    }

    /// The index of the object with `id`, if it is still in the scene.
    pub fn index_of(&self, id: u64) -> Option<usize> {
        self.objects.iter().position(|o| o.id == id)
    }

    /// What a shopper in the aisle takes from `board`: in each column, the
    /// top item of the front-most stack (nothing stands on it, nothing is
    /// in front of it).
    pub fn shopper_items(&self, board: usize) -> Vec<usize> {
        let over = |a: &SceneObject, b: &SceneObject| (a.x - b.x).abs() < b.product.width_m / 2.0;
        let on = |upper: &SceneObject, lower: &SceneObject| {
            upper.stack > lower.stack && over(upper, lower) && (upper.y - lower.y).abs() < lower.product.depth_m / 2.0
        };
        let before = |front: &SceneObject, o: &SceneObject| over(front, o) && front.y < o.y - o.product.depth_m / 2.0;
        let on_board: Vec<&SceneObject> = self.objects.iter().filter(|o| o.board == board).collect();
        (0..self.objects.len())
            .filter(|&i| {
                let o = &self.objects[i];
                o.board == board && !on_board.iter().any(|other| on(other, o) || before(other, o))
            })
            .collect()
    }

    /// The objects a held `product` may press into: soft packs, when it is
    /// one (interleaved bags overlap).
    pub fn yielding_to(&self, product: &Product) -> Vec<usize> {
        if product.shape != protocol::Shape::SoftPack {
            return Vec::new();
        }
        self.objects.iter().enumerate().filter(|(_, o)| o.product.shape == protocol::Shape::SoftPack).map(|(i, _)| i).collect()
    }

    /// Every solid: boards (and lips) first, then the fixtures, then the
    /// objects.
    pub fn solids(&self) -> Vec<Solid> {
        let u = &self.unit;
        let mut solids = Vec::with_capacity(u.board_tops_m.len() * 2 + self.objects.len());
        for board in 0..u.board_tops_m.len() {
            let frame = u.shelf_frame(board);
            let centre = frame * Point3::new(u.width_m / 2.0, u.depth_m / 2.0, -u.board_thickness_m / 2.0);
            let half = [u.width_m / 2.0, u.depth_m / 2.0, u.board_thickness_m / 2.0].map(|v| v as f32);
            solids.push(Solid {
                shape: SharedShape::cuboid(half[0], half[1], half[2]),
                pose: to_f32(&Isometry3::from_parts(Translation3::from(centre.coords), frame.rotation)),
                object: None,
            });
            if u.lip_m > 0.0 {
                let lip = frame * Point3::new(u.width_m / 2.0, 0.005, u.lip_m / 2.0);
                solids.push(Solid {
                    shape: SharedShape::cuboid(half[0], 0.005, (u.lip_m / 2.0) as f32),
                    pose: to_f32(&Isometry3::from_parts(Translation3::from(lip.coords), frame.rotation)),
                    object: None,
                });
            }
        }
        for f in &self.fixtures {
            let half = f.half_extents.map(|v| v as f32);
            solids.push(Solid { shape: SharedShape::cuboid(half[0], half[1], half[2]), pose: to_f32(&f.pose), object: None });
        }
        for (i, o) in self.objects.iter().enumerate() {
            let (shape, local) = product_shape(&o.product);
            let at = u.shelf_frame(o.board) * o.centre_in_shelf();
            solids.push(Solid { shape, pose: to_f32(&at) * local, object: Some(i) });
            for (shape, part) in o.handle.iter().flat_map(|h| h.solids(&o.product)) {
                solids.push(Solid { shape, pose: to_f32(&at) * part, object: Some(i) });
            }
        }
        solids
    }
}

/// The scene a robot works in at a shelf location of `shelf`'s size: a
/// gondola with the board at 0.80 m and the next one at least 0.75 m above
/// (room for top grasps), 0.70 m in front of the robot, and the pick
/// station (the robot's tote) where the Fetch carries it.
pub fn execution_scene(shelf: &ShelfGeometry) -> Scene {
    let mut unit = ShelfUnit::gondola(shelf, 2, robot_agent::reach::CHECKED_BOARD_TOP_M, 0.70);
    unit.board_tops_m[1] = robot_agent::reach::CHECKED_BOARD_TOP_M + robot_agent::reach::overhead_m(shelf);
    let mut scene = Scene::new(unit);
    scene.pick_station = robot_agent::fetch::tote_in_base();
    scene
}

/// A reproducible scene: `count` items of `goal`'s slots (in filling order,
/// back row first) of `product` on board 0 of a unit sized by `shelf`,
/// each placed with the small errors of a real placement (±1.5 mm, ±1°)
/// drawn from `seed`.
pub fn arrangement_scene(
    product: &Product,
    goal: &Arrangement,
    shelf: &ShelfGeometry,
    count: usize,
    seed: u64,
) -> Result<Scene, protocol::arrangement::LayoutError> {
    let slots = goal.slots(product, shelf)?;
    Ok(slots_scene(product, shelf, &slots[..count.min(slots.len())], seed))
}

/// A scene holding `product` in exactly `slots` (supports before what
/// stands on them), with a little placement jitter.
pub fn slots_scene(product: &Product, shelf: &ShelfGeometry, slots: &[protocol::arrangement::Slot], seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // A second board above, far enough for the head camera to see the tops
    // of the tallest products below it.
    let mut unit = ShelfUnit::gondola(shelf, 2, 0.80, 0.70);
    unit.board_tops_m[1] = 0.80 + 0.45;
    let mut scene = Scene::new(unit);
    for slot in slots {
        let jitter = |rng: &mut ChaCha8Rng, r: f64| rng.random_range(-r..=r);
        let (dx, dy, dt) = (jitter(&mut rng, 0.0015), jitter(&mut rng, 0.0015), jitter(&mut rng, 1f64.to_radians()));
        scene.place(product, 0, slot.x + dx, slot.y + dy, slot.theta + dt);
    }
    scene
}

/// The first `count` slots a teacher stocks to show an arrangement on a
/// partly filled shelf (paper Sec. III-F, reuse): a corner growing along
/// rows, columns and stacks at once, as in optimal demonstration, so the
/// gaps and stacking are visible early. Supports come before what stands
/// on them.
pub fn teaching_corner(slots: &[protocol::arrangement::Slot], count: usize) -> Vec<protocol::arrangement::Slot> {
    let mut ordered = slots.to_vec();
    ordered.sort_by_key(|s| (u16::from(s.row) + u16::from(s.column) + u16::from(s.stack), s.stack, s.row, s.column));
    ordered.truncate(count);
    ordered
}

/// A shelf shoppers have half emptied: every other column taken whole
/// (columns 1, 3, …), so the items left stand apart with empty slots
/// between them, as on a store shelf between restocks.
pub fn every_other_column(slots: &[protocol::arrangement::Slot]) -> Vec<protocol::arrangement::Slot> {
    slots.iter().filter(|s| s.column % 2 == 0).copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Rows, Shape};

    fn can() -> Product {
        Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap()
    }

    #[test]
    fn items_settle_on_the_board_or_on_the_item_below() {
        let mut scene = Scene::new(ShelfUnit::gondola(&ShelfGeometry::default(), 1, 0.8, 0.55));
        assert_eq!(scene.place(&can(), 0, 0.1, 0.1, 0.0).stack, 0);
        let top = scene.place(&can(), 0, 0.101, 0.099, 0.0).clone();
        assert_eq!((top.stack, top.z), (1, 0.11));
        assert_eq!(scene.place(&can(), 0, 0.3, 0.1, 0.0).stack, 0);
    }

    #[test]
    fn the_shelf_frame_faces_the_robot() {
        let unit = ShelfUnit::gondola(&ShelfGeometry::default(), 1, 0.8, 0.55);
        let f = unit.shelf_frame(0);
        // Front-left corner (seen from the robot): ahead and to the left.
        assert!((f.translation.vector - Vector3::new(0.55, 0.5, 0.8)).norm() < 1e-12);
        // Along the board (x) is to the robot's right; into the shelf is ahead.
        assert!((f.rotation * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((f.rotation * Vector3::y() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn scenes_are_reproducible_from_their_seed() {
        let goal = Arrangement { rows: Rows::Count(2), columns: 2, stacks: 2, ..Arrangement::default() };
        let a = arrangement_scene(&can(), &goal, &ShelfGeometry::default(), 8, 7).unwrap();
        let b = arrangement_scene(&can(), &goal, &ShelfGeometry::default(), 8, 7).unwrap();
        assert_eq!(a.objects.iter().map(|o| (o.x, o.y, o.stack)).collect::<Vec<_>>(), b.objects.iter().map(|o| (o.x, o.y, o.stack)).collect::<Vec<_>>());
        assert_eq!(a.objects.iter().filter(|o| o.stack == 1).count(), 4);
        assert_eq!(a.solids().len(), 2 + 8);
    }
}
