//! `bench-perception`'s turned labels: each Table II product whose label
//! is on one face (the cereal box, the toothpaste, the candy bag) in a row
//! at the front of a board, 4 cm apart, the items turned by 0°, 90°, 180°
//! and −90° in turn, seen by the head camera from 0.5 to 1.2 m with both
//! sensors. Every item must be found once, and its label's yaw read within
//! 15° of the truth: seen, or told from the plain face across from it.

use nalgebra::Point3;
use serde::Serialize;

use protocol::{Product, Slot};
use robot_agent::devices::Frame;
use robot_agent::fetch::Intrinsics;
use robot_agent::perception::looks::{look_of, LabelFace};
use robot_agent::perception::{normalise_angle, perceive, CloudFrame, LabelEvidence, LabelReading, ObjectKind, PerceptionConfig, PlacedObject};
use robot_sim::scene::Scene;
use robot_sim::sensor::SensorModel;

use super::handled_bench::{capture_row, unit_at_range, RANGES_M};
use super::perception_bench::match_products;

/// The turns, in the order the row takes them.
pub const TURNS_DEG: [f64; 4] = [0.0, 90.0, 180.0, -90.0];

/// One product, sensor and distance.
#[derive(Debug, Clone, Serialize)]
pub struct TurnedResult {
    pub product: String,
    pub sensor: SensorModel,
    pub range_m: f64,
    pub objects_true: usize,
    pub products_found: usize,
    pub missed: usize,
    pub spurious: usize,
    /// Unknown objects (none should be: a turned item is still the product).
    pub unknown: usize,
    pub max_center_error_m: f64,
    pub labels: LabelScore,
}

/// How perception read the labels of the products it matched.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LabelScore {
    /// Matched products whose look has a label face.
    pub products: usize,
    /// Yaws read (seen, or told from the plain face across), those within
    /// 15° of the truth, and the largest error (degrees).
    pub read: usize,
    pub within_15deg: usize,
    pub max_error_deg: f64,
    /// Items seen side-on, a quarter turn round with neither end in view:
    /// the label's axis read (within 15° of the truth's, either way
    /// along it), its side not.
    pub sideways: usize,
    pub sideways_axis_within_15deg: usize,
    /// Neither end nor side in view (a back row behind a front one).
    pub out_of_view: usize,
}

impl LabelScore {
    /// Scores one reading against the label's true yaw.
    pub fn add(&mut self, reading: Option<LabelReading>, truth: f64) {
        self.products += 1;
        let error = |yaw: f64| normalise_angle(yaw - truth).abs().to_degrees();
        match reading {
            Some(label) if label.evidence == LabelEvidence::Sideways => {
                self.sideways += 1;
                let axis = error(label.yaw).min(error(label.yaw + std::f64::consts::PI));
                self.sideways_axis_within_15deg += usize::from(axis <= 15.0);
            }
            Some(label) => {
                self.read += 1;
                self.within_15deg += usize::from(error(label.yaw) <= 15.0);
                self.max_error_deg = self.max_error_deg.max(error(label.yaw));
            }
            None => self.out_of_view += 1,
        }
    }
}

impl TurnedResult {
    /// Every item found once and its label read within 15°.
    pub fn all_read(&self) -> bool {
        self.products_found == self.objects_true && self.missed == 0 && self.spurious == 0 && self.unknown == 0 && self.labels.within_15deg == self.objects_true
    }
}

/// The products the row is measured with.
pub fn labelled_products() -> Vec<Product> {
    protocol::product::table_ii_products().into_iter().filter(|p| look_of(p).is_some_and(|l| l.face == LabelFace::Front)).collect()
}

/// As many of `product` as the view holds at `range_m` (at most four) in
/// a row at the front of a board, turned by [`TURNS_DEG`] from `first`.
pub fn turned_frame(product: &Product, first: usize, range_m: f64, sensor: SensorModel, seed: u64) -> (Scene, Frame) {
    let reach = product.width_m.max(product.depth_m);
    let y = 0.04 + reach / 2.0;
    let unit = unit_at_range(product.height_m, y, range_m);
    let mut scene = Scene::new(unit.clone());
    let pitch = reach + 0.04;
    let k = Intrinsics::head_camera();
    let view_m = 0.85 * range_m * k.width as f64 / k.fx;
    let count = (1..=4).rev().find(|&n| (n - 1) as f64 * pitch + reach <= view_m).unwrap_or(1);
    let middle = unit.width_m / 2.0;
    let mut slots = Vec::new();
    for column in 0..count {
        let turn = TURNS_DEG[(first + column) % TURNS_DEG.len()].to_radians();
        let x = middle + (column as f64 - (count as f64 - 1.0) / 2.0) * pitch;
        // Each item a little off square, as placed by hand.
        let yaw = turn + 0.02 * ((seed + column as u64) % 5) as f64 - 0.04;
        scene.place(product, 0, x, y, yaw);
        slots.push(Slot { row: 0, column: column as u8, stack: 0, x, y, z: 0.0, theta: turn });
    }
    capture_row(scene, product, &slots, (middle, y), sensor, seed ^ 0x1abe1)
}

/// Every labelled product at every range, both sensors, the row starting
/// at a different turn at each range (so each turn stands at several
/// places in the view).
pub fn run(seed: u64) -> Vec<TurnedResult> {
    let mut results = Vec::new();
    for sensor in [SensorModel::Clean, SensorModel::Realistic] {
        for product in labelled_products() {
            for (i, range_m) in RANGES_M.into_iter().enumerate() {
                let (scene, frame) = turned_frame(&product, i, range_m, sensor, seed.wrapping_add(i as u64));
                results.push(measure(&product, range_m, sensor, &scene, &frame));
            }
        }
    }
    results
}

/// Perceives `frame` with the product known.
pub fn measure(product: &Product, range_m: f64, sensor: SensorModel, scene: &Scene, frame: &Frame) -> TurnedResult {
    let config = PerceptionConfig::default();
    let board = scene.unit.shelf_frame(0).translation.z;
    let objects: Vec<PlacedObject> = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(product), &config)
        .map(|p| p.objects)
        .unwrap_or_default()
        .into_iter()
        .filter(|o| (o.position[2] - board).abs() < 0.02)
        .collect();
    let truth: Vec<(Point3<f64>, u8)> = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
    let found: Vec<&PlacedObject> = objects.iter().filter(|o| o.kind == ObjectKind::Product).collect();
    // The clutter's foreign item stands well away from the row.
    let row_x: Vec<f64> = truth.iter().map(|(t, _)| t.y).collect();
    let (lo, hi) = row_x.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let reach = product.width_m.max(product.depth_m);
    let unknown = objects.iter().filter(|o| o.kind == ObjectKind::Unknown && o.position[1] > lo - reach && o.position[1] < hi + reach).count();
    let matching = match_products(&found, &truth, reach / 2.0);
    let mut result = TurnedResult {
        product: product.name.clone(),
        sensor,
        range_m,
        objects_true: truth.len(),
        products_found: found.len() - matching.spurious,
        missed: matching.missed,
        spurious: matching.spurious,
        unknown,
        max_center_error_m: matching.errors.iter().copied().fold(0.0, f64::max),
        labels: LabelScore::default(),
    };
    for &(f, t) in &matching.pairs {
        result.labels.add(found[f].label, scene.objects[t].theta);
    }
    result
}
