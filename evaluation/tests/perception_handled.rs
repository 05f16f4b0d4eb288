//! Products with handles (a mug, a water jug, a detergent bottle) are one
//! object each, whatever the distance and the sensor: their handle is no
//! second object, with the product known or not.

use evaluation::handled_bench::{handled_frame, measure, RANGES_M};
use robot_sim::handles::handled_products;
use robot_sim::sensor::SensorModel;

#[test]
fn every_handled_product_is_one_object_at_every_distance() {
    let mut failures = Vec::new();
    for sensor in [SensorModel::Clean, SensorModel::Realistic] {
        for (product, handle) in handled_products() {
            for (i, range_m) in RANGES_M.into_iter().enumerate() {
                let (scene, frame) = handled_frame(&product, handle, range_m, sensor, 3 + i as u64);
                let result = measure(&product, handle, range_m, sensor, &scene, &frame);
                println!("{}", serde_json::to_string(&result).unwrap());
                if !result.each_once() {
                    failures.push(result);
                }
            }
        }
    }
    assert!(failures.is_empty(), "seen other than once: {failures:#?}");
}
