//! `robot-agent bench-perception`: the pipeline over simulated frames of
//! every Table II task, finished and half finished, against the scene's
//! ground truth.

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use super::tasks::{table_ii, task_shelf, BenchmarkTask};
use crate::devices::Frame;
use crate::fetch::{HeadPose, PERCEIVE_TORSO_M};
use crate::perception::{perceive, CloudFrame, PerceptionConfig};
use crate::sim::camera::RayCastCamera;
use crate::sim::scene::{arrangement_scene, Scene};

/// A simulated frame of `task` with its first `count` items in place.
pub fn task_frame(task: &BenchmarkTask, count: usize, seed: u64) -> (Scene, Frame) {
    let shelf = task_shelf();
    let scene = arrangement_scene(&task.product, &task.goal, &shelf, count, seed).expect("Table II tasks fit their shelf");
    // Look at the middle of the finished arrangement's footprint.
    let slots = task.goal.slots(&task.product, &shelf).expect("fits");
    let (cx, cy) = slots.iter().fold((0.0, 0.0), |(a, b), s| (a + s.x, b + s.y));
    let n = slots.len().max(1) as f64;
    let target = scene.unit.shelf_frame(0) * Point3::new(cx / n, cy / n, 0.0);
    let head = HeadPose::looking_at(Vector3::new(target.x, target.y, target.z), PERCEIVE_TORSO_M);
    let frame = RayCastCamera::head_camera(head).capture(&scene, seed ^ 0xcafe);
    (scene, frame)
}

/// The benchmark's result line.
#[derive(Debug, Clone, Serialize)]
pub struct PerceptionBenchReport {
    pub scenes: usize,
    pub objects_true: usize,
    pub objects_found: usize,
    /// Found objects matched to no true object, or true ones missed.
    pub missed: usize,
    pub spurious: usize,
    pub stack_errors: usize,
    pub mean_center_error_m: f64,
    pub max_center_error_m: f64,
    pub ms_per_frame_median: f64,
    pub points_per_frame: usize,
    pub per_task: Vec<TaskResult>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TaskResult {
    pub id: u8,
    pub objects_true: usize,
    pub objects_found: usize,
    pub stack_errors: usize,
    pub max_center_error_m: f64,
}

/// Runs the pipeline on every task, finished and half finished; each
/// frame is perceived `repeats` times for the timing.
pub fn run(seed: u64, repeats: usize) -> PerceptionBenchReport {
    let config = PerceptionConfig::default();
    let mut report = PerceptionBenchReport {
        scenes: 0,
        objects_true: 0,
        objects_found: 0,
        missed: 0,
        spurious: 0,
        stack_errors: 0,
        mean_center_error_m: 0.0,
        max_center_error_m: 0.0,
        ms_per_frame_median: 0.0,
        points_per_frame: 0,
        per_task: Vec::new(),
    };
    let mut times = Vec::new();
    let mut errors = Vec::new();
    for task in table_ii() {
        let total = task.items(&task_shelf());
        let mut result = TaskResult { id: task.id, objects_true: 0, objects_found: 0, stack_errors: 0, max_center_error_m: 0.0 };
        for count in [total.div_ceil(2), total] {
            let (scene, frame) = task_frame(&task, count, seed.wrapping_add(u64::from(task.id) * 31 + count as u64));
            let mut perception = None;
            for _ in 0..repeats.max(1) {
                let t = Instant::now();
                perception = Some(perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&task.product), &config));
                times.push(t.elapsed().as_secs_f64() * 1000.0);
            }
            report.scenes += 1;
            report.points_per_frame = frame.cloud.points.len();
            let found = match perception.expect("ran once") {
                Ok(p) => p.objects,
                Err(_) => Vec::new(),
            };
            // Ground truth: bottom centres in base_link.
            let truth: Vec<(Point3<f64>, u8)> = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
            let mut used = vec![false; truth.len()];
            for f in &found {
                let p = Point3::new(f.position[0], f.position[1], f.position[2]);
                let nearest = truth
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| !used[*i])
                    .map(|(i, (t, s))| (i, ((t.x - p.x).powi(2) + (t.y - p.y).powi(2)).sqrt() + if *s == f.stack { 0.0 } else { 1.0 }, *s))
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                match nearest {
                    Some((i, d, s)) if d < 1.0 + task.product.width_m.max(task.product.depth_m) / 2.0 => {
                        used[i] = true;
                        let planar = if s == f.stack { d } else { d - 1.0 };
                        if s != f.stack {
                            report.stack_errors += 1;
                            result.stack_errors += 1;
                        }
                        errors.push(planar);
                        result.max_center_error_m = result.max_center_error_m.max(planar);
                    }
                    _ => report.spurious += 1,
                }
            }
            report.missed += used.iter().filter(|u| !**u).count();
            report.objects_true += truth.len();
            report.objects_found += found.len();
            result.objects_true += truth.len();
            result.objects_found += found.len();
        }
        report.per_task.push(result);
    }
    times.sort_by(f64::total_cmp);
    report.ms_per_frame_median = times.get(times.len() / 2).copied().unwrap_or(0.0);
    report.mean_center_error_m = if errors.is_empty() { 0.0 } else { errors.iter().sum::<f64>() / errors.len() as f64 };
    report.max_center_error_m = errors.iter().copied().fold(0.0, f64::max);
    report
}
