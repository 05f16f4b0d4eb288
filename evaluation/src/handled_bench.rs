//! `bench-perception`'s handled products: a mug, a water jug and a
//! detergent bottle (`robot_sim::handles`), three of one product in a row
//! (two where three would not fit in the view) with their handles turned
//! left (out), right and (round ones) back right, seen by the head camera
//! from 0.5 to 1.2 m with both sensors. Each must come out as one object:
//! one product with the product known, one unknown object without it.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use protocol::{Product, ShelfGeometry, Slot};
use robot_agent::devices::Frame;
use robot_agent::fetch::{HeadPose, Intrinsics, PERCEIVE_TORSO_M};
use robot_agent::perception::{perceive, CloudFrame, ObjectKind, PerceptionConfig, PlacedObject};
use robot_sim::camera::RayCastCamera;
use robot_sim::clutter::{add_clutter, foreign_item};
use robot_sim::handles::{handled_products, Handle};
use robot_sim::scene::{Scene, ShelfUnit};
use robot_sim::sensor::SensorModel;

use super::perception_bench::match_products;

/// The viewing distances measured (camera to the middle item's centre).
pub const RANGES_M: [f64; 4] = [0.5, 0.7, 0.9, 1.2];

/// One product, sensor and distance.
#[derive(Debug, Clone, Serialize)]
pub struct HandledResult {
    pub product: String,
    pub sensor: SensorModel,
    pub range_m: f64,
    pub objects_true: usize,
    /// With the product known: products matched, true ones missed,
    /// products matching nothing, unknown objects besides the foreign item.
    pub products_found: usize,
    pub missed: usize,
    pub spurious: usize,
    pub unknown_other: usize,
    pub max_center_error_m: f64,
    /// Without the product: unknown objects, and how many true items are
    /// covered by exactly one of them.
    pub unknown_objects: usize,
    pub items_seen_once: usize,
}

impl HandledResult {
    /// Every item once in both modes, nothing else.
    pub fn each_once(&self) -> bool {
        self.products_found == self.objects_true
            && self.missed == 0
            && self.spurious == 0
            && self.unknown_other == 0
            && self.unknown_objects == self.objects_true
            && self.items_seen_once == self.objects_true
    }
}

/// Three of `product` with `handle` in a row at the front of a board,
/// placed so the camera sees the middle one from `range_m`, by `sensor`.
pub fn handled_frame(product: &Product, handle: Handle, range_m: f64, sensor: SensorModel, seed: u64) -> (Scene, Frame) {
    let y = 0.04 + product.depth_m / 2.0;
    let unit = unit_at_range(product.height_m, y, range_m);
    let mut scene = Scene::new(unit.clone());
    // Three in a row, or two where three would not fit in the view (at
    // 0.5 m it is 0.55 m across): an object cut by the image border is
    // measured by what shows of it, which is another question.
    let pitch = product.width_m + handle.reach_m + 0.03;
    let k = Intrinsics::head_camera();
    let view_m = 0.85 * range_m * k.width as f64 / k.fx;
    let count = if 2.0 * pitch + product.width_m + 2.0 * handle.reach_m <= view_m { 3 } else { 2 };
    let middle = unit.width_m / 2.0;
    // A box faces the aisle either way round; a round body may turn.
    let turned = if product.shape.round() { std::f64::consts::FRAC_PI_4 } else { 0.0 };
    let yaws = [std::f64::consts::PI, 0.0, turned];
    let mut slots = Vec::new();
    for (column, yaw) in yaws.into_iter().take(count).enumerate() {
        let x = middle + (column as f64 - (count as f64 - 1.0) / 2.0) * pitch;
        scene.place_handled(product, handle, 0, x, y, yaw + 0.01 * (seed % 7) as f64);
        slots.push(Slot { row: 0, column: column as u8, stack: 0, x, y, z: 0.0, theta: yaw });
    }
    capture_row(scene, product, &slots, (middle, y), sensor, seed ^ 0xbeef)
}

/// The frame of a row of `product` standing on `slots` of board 0 (with
/// the store's clutter for a cluttered `sensor`), seen by the head camera
/// from the perceiving torso, aimed at `(x, y)` of the board at half the
/// product's height.
pub fn capture_row(mut scene: Scene, product: &Product, slots: &[Slot], (x, y): (f64, f64), sensor: SensorModel, seed: u64) -> (Scene, Frame) {
    if sensor.cluttered() {
        add_clutter(&mut scene, product, slots);
    }
    let target = scene.unit.shelf_frame(0) * Point3::new(x, y, product.height_m / 2.0);
    let head = HeadPose::looking_at(target.coords, PERCEIVE_TORSO_M);
    let camera = RayCastCamera { noise: sensor.noise(), ..RayCastCamera::head_camera(head) };
    let frame = camera.capture(&scene, seed);
    (scene, frame)
}

/// A gondola whose bottom board puts an item `height_m` tall standing `y`
/// into the board `range_m` from the head camera, which looks down at it
/// at 35°, as at a shelf at chest height.
pub fn unit_at_range(height_m: f64, y: f64, range_m: f64) -> ShelfUnit {
    let shelf = ShelfGeometry::default();
    let elevation = 35f64.to_radians();
    let mut camera_at = HeadPose { torso_lift_m: PERCEIVE_TORSO_M, pan_rad: 0.0, tilt_rad: 0.0 }.depth_optical_in_base().translation.vector;
    let mut unit = ShelfUnit::gondola(&shelf, 2, 0.8, 0.7);
    // The camera moves as the head turns to the target: a few rounds.
    for _ in 0..3 {
        let target = camera_at + Vector3::new(range_m * elevation.cos(), 0.0, -range_m * elevation.sin());
        let top = target.z - height_m / 2.0;
        unit = ShelfUnit::gondola(&shelf, 2, top, target.x - y);
        unit.board_tops_m[1] = top + (height_m + 0.25).max(0.45);
        camera_at = HeadPose::looking_at(target, PERCEIVE_TORSO_M).depth_optical_in_base().translation.vector;
    }
    unit
}

/// Every handled product at every range, by both sensors.
pub fn run(seed: u64) -> Vec<HandledResult> {
    let mut results = Vec::new();
    for sensor in [SensorModel::Clean, SensorModel::Realistic] {
        for (product, handle) in handled_products() {
            for (i, range_m) in RANGES_M.into_iter().enumerate() {
                let (scene, frame) = handled_frame(&product, handle, range_m, sensor, seed.wrapping_add(i as u64));
                results.push(measure(&product, handle, range_m, sensor, &scene, &frame));
            }
        }
    }
    results
}

/// Perceives `frame` with the product known and without it.
pub fn measure(product: &Product, handle: Handle, range_m: f64, sensor: SensorModel, scene: &Scene, frame: &Frame) -> HandledResult {
    let config = PerceptionConfig::default();
    let board = scene.unit.shelf_frame(0).translation.z;
    let on_board = |objects: Vec<PlacedObject>| -> Vec<PlacedObject> { objects.into_iter().filter(|o| (o.position[2] - board).abs() < 0.02).collect() };
    let perceived = |product: Option<&Product>| {
        on_board(perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), product, &config).map(|p| p.objects).unwrap_or_default())
    };
    let truth: Vec<(Point3<f64>, u8)> = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
    let foreign = foreign_item(scene);
    // (Seen from far, only its top shows and its centre leans forward.)
    let near_foreign = |o: &PlacedObject| foreign.is_some_and(|f| (o.position[0] - f.x).hypot(o.position[1] - f.y) < 0.06);
    // The product known.
    let known = perceived(Some(product));
    let found: Vec<&PlacedObject> = known.iter().filter(|o| o.kind == ObjectKind::Product).collect();
    let matching = match_products(&found, &truth, product.width_m.max(product.depth_m) / 2.0);
    let unknown_other = known.iter().filter(|o| o.kind == ObjectKind::Unknown && !near_foreign(o)).count();
    // Unknown: each item covered by one object, whose box holds its body.
    let unknown: Vec<PlacedObject> = perceived(None).into_iter().filter(|o| !near_foreign(o)).collect();
    let reach = product.width_m.max(product.depth_m) / 2.0 + handle.reach_m;
    let items_seen_once =
        truth.iter().filter(|(t, _)| unknown.iter().filter(|o| (o.position[0] - t.x).hypot(o.position[1] - t.y) < reach).count() == 1).count();
    HandledResult {
        product: product.name.clone(),
        sensor,
        range_m,
        objects_true: truth.len(),
        products_found: found.len() - matching.spurious,
        missed: matching.missed,
        spurious: matching.spurious,
        unknown_other,
        max_center_error_m: matching.errors.iter().copied().fold(0.0, f64::max),
        unknown_objects: unknown.len(),
        items_seen_once,
    }
}
