//! A real Kinect frame (PCL's public test data, `tests/data/real-kinect/`):
//! the pipeline, with no camera pose and no product, must find the two
//! annotated items, each once, and nothing else untruncated within 1 m.

use std::path::PathBuf;

use robot_agent::perception::{pcd, perceive, CloudFrame, ObjectKind, PerceptionConfig, PlacedObject};

fn frame() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/real-kinect/frame_20121214T142255.814212.pcd")
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn the_laptop_and_the_box_each_once_and_nothing_else_near() {
    let cloud = pcd::read(&frame()).expect("the real frame reads");
    assert_eq!((cloud.width, cloud.height), (640, 480));
    let seen = perceive(&cloud, CloudFrame::CameraUnposed, None, &PerceptionConfig::default()).expect("perceived");
    assert!(seen.objects.iter().all(|o| o.kind == ObjectKind::Unknown));
    let camera = |o: &PlacedObject| o.camera_xyz.expect("a camera-frame cloud gives camera positions");
    // The annotation's centres (camera frame, "roughly").
    let annotated = [("laptop", [-0.10, -0.02, 0.82]), ("box", [0.19, 0.01, 0.90])];
    let mut matched = Vec::new();
    for (name, centre) in annotated {
        let near: Vec<&PlacedObject> = seen.objects.iter().filter(|o| distance(camera(o), centre) < 0.08).collect();
        assert_eq!(near.len(), 1, "{name}: {} objects near {centre:?}: {:?}", near.len(), seen.objects);
        assert!(!near[0].truncated, "{name} is in full view");
        matched.push(near[0].clone());
    }
    // The box: about 25 × 15 × 10 cm.
    let the_box = &matched[1];
    let (long, short) = (the_box.footprint[0].max(the_box.footprint[1]), the_box.footprint[0].min(the_box.footprint[1]));
    assert!((0.21..0.30).contains(&long) && (0.12..0.20).contains(&short), "box footprint {:?}", the_box.footprint);
    assert!((0.06..0.13).contains(&the_box.height_m), "box height {}", the_box.height_m);
    // Anything else within 1 m of the camera is cut by the view (the chair
    // caster at the right border).
    for o in &seen.objects {
        let c = camera(o);
        let near_camera = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() < 1.0;
        if near_camera && !matched.contains(o) {
            assert!(o.truncated, "an object within 1 m that is not annotated: {o:?}");
        }
    }
    // The clutter beyond the Carmine's 1.4 m is background, counted.
    assert!(seen.background.beyond_range > 10_000, "{:?}", seen.background);
}
