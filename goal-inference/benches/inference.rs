//! Goal-inference speed: ranking the whole hypothesis space with the top 4,
//! and estimating τ_M from 70 placed objects. Targets (issue): ranking
//! ≤ 2 µs median, estimation ≤ 10 µs. Recorded in BENCHMARKS.md.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use goal_inference::prior::PriorParams;
use goal_inference::*;
use protocol::{Arrangement, Product, Rows, Shape, ShelfGeometry};

fn seventy_objects(product: &Product) -> Vec<Placement> {
    // 2 rows × 7 columns × 5 stacks = 70 tin cans.
    let goal = Arrangement { rows: Rows::Count(2), columns: 7, stacks: 5, ..Arrangement::default() };
    let shelf = ShelfGeometry { width_m: 1.0, depth_m: 0.4, clearance_m: 0.6 };
    goal.slots(product, &shelf).unwrap().into_iter().map(|s| Placement { x: s.x, y: s.y, theta: 0.0, stack: s.stack }).collect()
}

fn bench(c: &mut Criterion) {
    let product = Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap();
    let placements = seventy_objects(&product);
    assert_eq!(placements.len(), 70);
    for with_layout in [false, true] {
        let space = HypothesisSpace::new(with_layout);
        let prior = Prior::table_i(&space, PriorParams::default());
        let obs = estimate(&product, &placements[..3]);
        let constraints = Constraints::default();
        let mut ranking = Ranking::default();
        c.bench_function(&format!("rank {} hypotheses + top 4", space.len()), |b| {
            b.iter(|| {
                ranking.update(&space, &prior, black_box(&obs), black_box(&constraints));
                black_box(ranking.top(&space, 4))
            })
        });
    }
    c.bench_function("estimate tau_M from 70 objects", |b| b.iter(|| black_box(estimate(&product, black_box(&placements)))));
}

criterion_group!(benches, bench);
criterion_main!(benches);
