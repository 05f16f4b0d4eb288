//! `robot-agent bench-perception`: the pipeline over simulated frames of
//! every Table II task, finished and half finished, against the scene's
//! ground truth, with the clean sensor and with the structured-light one
//! (whose scenes carry the store's clutter and a foreign item on the
//! board, which must come out as an unknown object). Every third item
//! stands turned round (label to the back, as a shopper puts one back), so
//! the labels' yaws are measured on the same frames.

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use super::handled_bench::HandledResult;
use super::labels_bench::{LabelScore, TurnedResult};
use super::tasks::{table_ii, task_shelf, BenchmarkTask};
use robot_agent::devices::Frame;
use robot_agent::fetch::{HeadPose, PERCEIVE_TORSO_M};
use robot_agent::perception::looks::{look_of, LabelFace};
use robot_agent::perception::{perceive, CloudFrame, ObjectKind, PerceptionConfig, PlacedObject};
use robot_sim::camera::RayCastCamera;
use robot_sim::clutter::{add_clutter, foreign_item};
use robot_sim::scene::{slots_scene, Scene};
use robot_sim::sensor::SensorModel;

/// A simulated frame of `task` with its first `count` items in place, by
/// the clean sensor.
pub fn task_frame(task: &BenchmarkTask, count: usize, seed: u64) -> (Scene, Frame) {
    task_frame_with(task, count, seed, SensorModel::Clean)
}

/// The same, by `sensor` (and in its world).
pub fn task_frame_with(task: &BenchmarkTask, count: usize, seed: u64, sensor: SensorModel) -> (Scene, Frame) {
    let slots = task.goal.slots(&task.product, &task_shelf()).expect("Table II tasks fit their shelf");
    task_frame_of(task, &slots[..count.min(slots.len())], seed, sensor)
}

/// The task's shelf holding its product in `stocked` (some of the goal's
/// slots), seen from the head camera by `sensor`.
pub fn task_frame_of(task: &BenchmarkTask, stocked: &[protocol::arrangement::Slot], seed: u64, sensor: SensorModel) -> (Scene, Frame) {
    let shelf = task_shelf();
    let mut scene = slots_scene(&task.product, &shelf, stocked, seed);
    // The products are symmetric under a half turn: only the label moves.
    for object in scene.objects.iter_mut().filter(|o| o.id % 3 == 2) {
        object.theta += std::f64::consts::PI;
    }
    // Look at the middle of the finished arrangement's footprint.
    let slots = task.goal.slots(&task.product, &shelf).expect("fits");
    if sensor.cluttered() {
        add_clutter(&mut scene, &task.product, &slots);
    }
    let (cx, cy) = slots.iter().fold((0.0, 0.0), |(a, b), s| (a + s.x, b + s.y));
    let n = slots.len().max(1) as f64;
    let target = scene.unit.shelf_frame(0) * Point3::new(cx / n, cy / n, 0.0);
    let head = HeadPose::looking_at(Vector3::new(target.x, target.y, target.z), PERCEIVE_TORSO_M);
    let camera = RayCastCamera { noise: sensor.noise(), ..RayCastCamera::head_camera(head) };
    let frame = camera.capture(&scene, seed ^ 0xcafe);
    (scene, frame)
}

/// The benchmark's result: both sensors on the same scenes.
#[derive(Debug, Clone, Serialize)]
pub struct PerceptionBenchReport {
    pub clean: SensorReport,
    pub realistic: SensorReport,
    /// Products with handles (mugs, jugs, bottles), three in a row, seen
    /// from 0.5 to 1.2 m by both sensors.
    pub handled: Vec<HandledResult>,
    /// The labelled products turned round and a quarter round.
    pub turned: Vec<TurnedResult>,
}

/// One sensor's figures.
#[derive(Debug, Clone, Serialize)]
pub struct SensorReport {
    pub sensor: SensorModel,
    pub scenes: usize,
    pub objects_true: usize,
    /// Objects reported as the product.
    pub objects_found: usize,
    /// Product objects matched to no true object, or true ones missed.
    pub missed: usize,
    pub spurious: usize,
    pub stack_errors: usize,
    pub mean_center_error_m: f64,
    pub max_center_error_m: f64,
    /// Foreign items on the board, and how many came out as one unknown
    /// object within 2 cm of their centre.
    pub foreign_items: usize,
    pub foreign_found_as_unknown: usize,
    /// Unknown objects on the board that are no foreign item (the product
    /// not recognised, or noise).
    pub unknown_other: usize,
    /// The largest product bias (`TaskResult::bias_m`) over the tasks.
    pub max_bias_m: f64,
    /// The labels of the products matched whose look has a label face.
    pub labels: LabelScore,
    pub ms_per_frame_median: f64,
    pub points_per_frame: usize,
    pub per_task: Vec<TaskResult>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TaskResult {
    pub id: u8,
    pub product: String,
    pub objects_true: usize,
    pub objects_found: usize,
    pub stack_errors: usize,
    pub max_center_error_m: f64,
    /// The mean of the found centres' offsets from the true ones, along the
    /// board and into the shelf, and its length: the product's bias, which
    /// the errors' spread does not show.
    pub bias_along_m: f64,
    pub bias_into_m: f64,
    pub bias_m: f64,
}

/// Runs both sensors.
pub fn run(seed: u64, repeats: usize) -> PerceptionBenchReport {
    PerceptionBenchReport {
        clean: run_sensor(SensorModel::Clean, seed, repeats),
        realistic: run_sensor(SensorModel::Realistic, seed, repeats),
        handled: super::handled_bench::run(seed),
        turned: super::labels_bench::run(seed),
    }
}

/// Runs the pipeline on every task, finished and half finished; each
/// frame is perceived `repeats` times for the timing.
pub fn run_sensor(sensor: SensorModel, seed: u64, repeats: usize) -> SensorReport {
    let config = PerceptionConfig::default();
    let mut report = SensorReport {
        sensor,
        scenes: 0,
        objects_true: 0,
        objects_found: 0,
        missed: 0,
        spurious: 0,
        stack_errors: 0,
        mean_center_error_m: 0.0,
        max_center_error_m: 0.0,
        foreign_items: 0,
        foreign_found_as_unknown: 0,
        unknown_other: 0,
        max_bias_m: 0.0,
        labels: LabelScore::default(),
        ms_per_frame_median: 0.0,
        points_per_frame: 0,
        per_task: Vec::new(),
    };
    let mut times = Vec::new();
    let mut errors = Vec::new();
    for task in table_ii() {
        let total = task.items(&task_shelf());
        let mut result = TaskResult {
            id: task.id,
            product: task.product.name.clone(),
            objects_true: 0,
            objects_found: 0,
            stack_errors: 0,
            max_center_error_m: 0.0,
            bias_along_m: 0.0,
            bias_into_m: 0.0,
            bias_m: 0.0,
        };
        let mut offsets = Vec::new();
        for count in [total.div_ceil(2), total] {
            let (scene, frame) = task_frame_with(&task, count, seed.wrapping_add(u64::from(task.id) * 31 + count as u64), sensor);
            let mut perception = None;
            for _ in 0..repeats.max(1) {
                let t = Instant::now();
                perception = Some(perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&task.product), &config));
                times.push(t.elapsed().as_secs_f64() * 1000.0);
            }
            report.scenes += 1;
            report.points_per_frame = frame.cloud.points.len();
            let all = perception.expect("ran once").map(|p| p.objects).unwrap_or_default();
            // Only what stands on the task's board counts.
            let board = scene.unit.shelf_frame(0).translation.z;
            let on_board: Vec<&PlacedObject> =
                all.iter().filter(|o| (o.position[2] - board).abs() < 0.02 + f64::from(o.stack) * task.product.height_m).collect();
            let found: Vec<&PlacedObject> = on_board.iter().copied().filter(|o| o.kind == ObjectKind::Product).collect();
            let unknown: Vec<&PlacedObject> = on_board.iter().copied().filter(|o| o.kind == ObjectKind::Unknown).collect();
            let foreign = foreign_item(&scene);
            if let Some(item) = foreign {
                report.foreign_items += 1;
                let near = |o: &PlacedObject| (o.position[0] - item.x).hypot(o.position[1] - item.y) < 0.02;
                report.foreign_found_as_unknown += usize::from(unknown.iter().filter(|o| near(o)).count() == 1);
                report.unknown_other += unknown.iter().filter(|o| !near(o)).count();
            } else {
                report.unknown_other += unknown.len();
            }
            // Ground truth: bottom centres in base_link.
            let truth: Vec<(Point3<f64>, u8)> = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
            let matching = match_products(&found, &truth, task.product.width_m.max(task.product.depth_m) / 2.0);
            if look_of(&task.product).is_some_and(|l| l.face == LabelFace::Front) {
                let yaws: Vec<f64> = scene.objects.iter().map(|o| o.theta).collect();
                score_labels(&mut report, &found, &yaws, &matching);
            }
            report.stack_errors += matching.stack_errors;
            result.stack_errors += matching.stack_errors;
            report.spurious += matching.spurious;
            report.missed += matching.missed;
            result.max_center_error_m = matching.errors.iter().copied().fold(result.max_center_error_m, f64::max);
            errors.extend(matching.errors);
            offsets.extend(matching.offsets);
            report.objects_true += truth.len();
            report.objects_found += found.len();
            result.objects_true += truth.len();
            result.objects_found += found.len();
        }
        if !offsets.is_empty() {
            // base_link x is into the shelf, -y along the board.
            let n = offsets.len() as f64;
            result.bias_into_m = offsets.iter().map(|o| o.0).sum::<f64>() / n;
            result.bias_along_m = -offsets.iter().map(|o| o.1).sum::<f64>() / n;
            result.bias_m = result.bias_into_m.hypot(result.bias_along_m);
        }
        report.per_task.push(result);
    }
    times.sort_by(f64::total_cmp);
    report.max_bias_m = report.per_task.iter().map(|t| t.bias_m).fold(0.0, f64::max);
    report.ms_per_frame_median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    report.mean_center_error_m = if errors.is_empty() { 0.0 } else { errors.iter().sum::<f64>() / errors.len() as f64 };
    report.max_center_error_m = errors.iter().copied().fold(0.0, f64::max);
    report
}

/// Adds the labels of the matched products to `report`: `yaws` are the
/// true objects' yaws (a label faces the aisle at 0).
pub(crate) fn score_labels(report: &mut SensorReport, found: &[&PlacedObject], yaws: &[f64], matching: &Matching) {
    for &(f, t) in &matching.pairs {
        report.labels.add(found[f].label, yaws[t]);
    }
}

/// How the found products match the true ones.
pub(crate) struct Matching {
    /// Planar centre errors of the matched ones, and their offsets (found
    /// minus true, base_link x and y).
    pub errors: Vec<f64>,
    pub offsets: Vec<(f64, f64)>,
    pub stack_errors: usize,
    pub spurious: usize,
    pub missed: usize,
    /// (found, true) index pairs of the matches.
    pub pairs: Vec<(usize, usize)>,
}

/// Each found product takes the nearest unmatched true object (a wrong
/// stack level counts 1 m further), within `reach` of its centre.
pub(crate) fn match_products(found: &[&PlacedObject], truth: &[(Point3<f64>, u8)], reach: f64) -> Matching {
    let mut matching = Matching { errors: Vec::new(), offsets: Vec::new(), stack_errors: 0, spurious: 0, missed: 0, pairs: Vec::new() };
    let mut used = vec![false; truth.len()];
    for (index, f) in found.iter().enumerate() {
        let p = Point3::new(f.position[0], f.position[1], f.position[2]);
        let nearest = truth
            .iter()
            .enumerate()
            .filter(|(i, _)| !used[*i])
            .map(|(i, (t, s))| (i, ((t.x - p.x).powi(2) + (t.y - p.y).powi(2)).sqrt() + if *s == f.stack { 0.0 } else { 1.0 }, *s))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match nearest {
            Some((i, d, s)) if d < 1.0 + reach => {
                used[i] = true;
                matching.pairs.push((index, i));
                if s != f.stack {
                    matching.stack_errors += 1;
                }
                matching.errors.push(if s == f.stack { d } else { d - 1.0 });
                matching.offsets.push((p.x - truth[i].0.x, p.y - truth[i].0.y));
            }
            _ => matching.spurious += 1,
        }
    }
    matching.missed = used.iter().filter(|u| !**u).count();
    matching
}
