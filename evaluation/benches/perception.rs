//! Perception of one full-resolution 640 × 480 frame (Table II task 2,
//! finished: four stacks of two tin cans), cloud to objects.

use criterion::{criterion_group, criterion_main, Criterion};
use evaluation::perception_bench::task_frame;
use evaluation::tasks::{table_ii, task_shelf};
use robot_agent::perception::{perceive, CloudFrame, PerceptionConfig};

fn perception(c: &mut Criterion) {
    let task = table_ii().into_iter().find(|t| t.id == 2).expect("task 2");
    let (_, frame) = task_frame(&task, task.items(&task_shelf()), 1);
    let config = PerceptionConfig::default();
    c.bench_function("perceive_640x480_task2", |b| {
        b.iter(|| perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&task.product), &config).expect("perceived"))
    });
}

criterion_group!(benches, perception);
criterion_main!(benches);
