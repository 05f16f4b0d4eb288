//! The perception pipeline on the simulator's head-camera frames of the
//! Table II scenes, against the scenes' truth.

use evaluation::perception_bench::task_frame;
use evaluation::tasks::{table_ii, task_shelf};
use evaluation::tasks_bench::bench_executor;
use nalgebra::Point3;
use protocol::{Arrangement, Gap, Product, Rows, Shape, ShelfGeometry};
use robot_agent::fetch::{HeadPose, PERCEIVE_TORSO_M};
use robot_agent::fetch_executor::FetchConfig;
use robot_agent::perception::{perceive, CloudFrame, PerceptionConfig, PerceptionError, PlacedObject};
use robot_sim::camera::RayCastCamera;
use robot_sim::scene::{arrangement_scene, execution_scene, Scene, ShelfUnit};

/// Perceives `scene` from the standard viewpoint; returns the found
/// objects and the scene's true bottom centres (base_link).
fn perceive_scene(scene: &Scene, product: &Product, look_at: Point3<f64>) -> (Vec<PlacedObject>, Vec<(Point3<f64>, u8)>) {
    let head = HeadPose::looking_at(look_at.coords, PERCEIVE_TORSO_M);
    let frame = RayCastCamera::head_camera(head).capture(scene, 11);
    let found = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(product), &PerceptionConfig::default()).unwrap().objects;
    let truth = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
    (found, truth)
}

/// Every true object has one found object within 1 cm at its stack level.
fn assert_matches(found: &[PlacedObject], truth: &[(Point3<f64>, u8)]) {
    let tolerance_m = 0.01;
    assert_eq!(found.len(), truth.len(), "found {found:?}");
    for (t, stack) in truth {
        let best = found
            .iter()
            .filter(|f| f.stack == *stack)
            .map(|f| ((f.position[0] - t.x).powi(2) + (f.position[1] - t.y).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(best < tolerance_m, "object at {t} (stack {stack}): nearest found {best:.4} m away");
    }
}

fn task_case(id: u8) {
    let task = table_ii().into_iter().find(|t| t.id == id).unwrap();
    let (scene, frame) = task_frame(&task, task.items(&task_shelf()), 5);
    let found = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&task.product), &PerceptionConfig::default()).unwrap().objects;
    let truth: Vec<_> = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
    assert_matches(&found, &truth);
}

#[test]
fn stacked_cans_are_counted_level_by_level() {
    task_case(2); // (2, 2, 2) tin cans: four stacks of two
}

#[test]
fn touching_cylinders_are_split() {
    task_case(3); // (1, 4, 1) tin cans, touching
}

/// Off-grid cylinders (rows nested in each other's hollows): the middle
/// can is surrounded on all sides and its top merges with theirs.
#[test]
fn off_grid_touching_cylinders_are_each_found() {
    task_case(6); // tin cans
    task_case(7); // soda cans
}

/// Interleaved soft packs: overlapping footprints in staggered rows.
#[test]
fn interleaved_bags_are_split_row_by_row() {
    task_case(8);
}

/// The camera sees a box's front face, not its back: a lone box is
/// placed from the face's points, not the centroid of its cells (which
/// leans forward).
#[test]
fn a_lone_box_or_bag_is_placed_from_its_front_face() {
    for id in [4u8, 5, 8] {
        let task = table_ii().into_iter().find(|t| t.id == id).unwrap();
        let slot = task.goal.slots(&task.product, &task_shelf()).unwrap()[0];
        let mut scene = execution_scene(&task_shelf());
        scene.place(&task.product, 0, slot.x, slot.y, 0.0);
        let mut robot = bench_executor(scene, &task.product, 3, FetchConfig::default());
        let seen = robot.perceive(&task.product, (0.2, 0.04)).unwrap();
        assert_eq!(seen.len(), 1, "task {id}: {seen:?}");
        assert!((seen[0].y - slot.y).abs() < 0.0025, "task {id}: depth {:.4} for {:.4}", seen[0].y, slot.y);
    }
}

#[test]
fn touching_boxes_are_split_by_their_footprint() {
    let product = table_ii().into_iter().find(|t| t.id == 4).unwrap().product;
    let goal = Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap::TOUCHING, ..Arrangement::default() };
    let scene = arrangement_scene(&product, &goal, &task_shelf(), 3, 3).unwrap();
    let centre = scene.unit.shelf_frame(0) * Point3::new(0.29, 0.035, 0.0);
    let (found, truth) = perceive_scene(&scene, &product, centre);
    assert_matches(&found, &truth);
}

#[test]
fn an_empty_shelf_has_a_surface_and_no_objects() {
    let scene = Scene::new(ShelfUnit::gondola(&ShelfGeometry::default(), 1, 0.8, 0.7));
    let product = table_ii()[0].product.clone();
    let centre = scene.unit.shelf_frame(0) * Point3::new(0.3, 0.2, 0.0);
    let head = HeadPose::looking_at(centre.coords, PERCEIVE_TORSO_M);
    let frame = RayCastCamera::head_camera(head).capture(&scene, 1);
    let p = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&product), &PerceptionConfig::default()).unwrap();
    assert_eq!(p.surfaces.len(), 1);
    assert!((p.surfaces[0].height_m - 0.8).abs() < 0.003, "{}", p.surfaces[0].height_m);
    assert!(p.objects.is_empty(), "{:?}", p.objects);
}

/// A product bigger than the shelf in view is a typed error.
#[test]
fn a_product_larger_than_the_shelf_is_refused() {
    let task = &table_ii()[0];
    let (_, frame) = task_frame(task, 1, 1);
    let huge = Product::new("pallet", Shape::Box, 0.9, 0.9, 0.5).unwrap();
    let result = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&huge), &PerceptionConfig::default());
    assert!(matches!(result, Err(PerceptionError::ProductTooLarge { .. })));
}

/// A recorded cloud comes in the camera frame: the support plane (not
/// the boxes' front faces) is found and turned to the board's edge, so
/// the layout comes out as on the shelf.
#[test]
fn without_a_camera_pose_the_support_plane_is_found() {
    for id in [1u8, 4, 6] {
        let task = table_ii().into_iter().find(|t| t.id == id).unwrap();
        let (scene, frame) = task_frame(&task, task.items(&task_shelf()), 2);
        let p = perceive(&frame.cloud, CloudFrame::CameraUnposed, Some(&task.product), &PerceptionConfig::default()).unwrap();
        assert!(p.surfaces[0].height_m.abs() < 0.005, "task {id}: the board is the plane: {}", p.surfaces[0].height_m);
        assert_eq!(p.objects.len(), scene.objects.len(), "task {id}: {:?}", p.objects);
        let pairs = |points: Vec<(f64, f64)>| {
            let mut d: Vec<f64> = points.iter().enumerate().flat_map(|(i, a)| points[i + 1..].iter().map(move |b| (a.0 - b.0).hypot(a.1 - b.1))).collect();
            d.sort_by(f64::total_cmp);
            d
        };
        let found = pairs(p.objects.iter().map(|o| (o.x, o.y)).collect());
        let truth = pairs(scene.objects.iter().map(|o| (o.x, o.y)).collect());
        for (f, t) in found.iter().zip(&truth) {
            assert!((f - t).abs() < 0.01, "task {id}: spacing {f:.4} against {t:.4}");
        }
    }
}

/// The realistic sensor in the cluttered store: the products are found as
/// products, within 1 cm, and the foreign item on the board (a carton no
/// whole number of cans explains) as the one unknown object there, never
/// cut into can-sized pieces.
#[test]
fn a_foreign_item_among_the_products_is_an_unknown_object() {
    use evaluation::perception_bench::task_frame_with;
    use robot_agent::perception::ObjectKind;
    use robot_sim::clutter::foreign_item;
    use robot_sim::sensor::SensorModel;
    for id in [2, 4, 8] {
        let task = table_ii().into_iter().find(|t| t.id == id).unwrap();
        let (scene, frame) = task_frame_with(&task, task.items(&task_shelf()), 9, SensorModel::Realistic);
        let seen = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(&task.product), &PerceptionConfig::default()).unwrap();
        let board = scene.unit.shelf_frame(0).translation.z;
        let on_board = |o: &&PlacedObject| (o.position[2] - board).abs() < 0.02 + f64::from(o.stack) * task.product.height_m;
        let products: Vec<PlacedObject> = seen.products().filter(on_board).cloned().collect();
        let truth: Vec<_> = scene.objects.iter().map(|o| (scene.unit.shelf_frame(o.board) * Point3::new(o.x, o.y, o.z), o.stack)).collect();
        assert_matches(&products, &truth);
        let unknown: Vec<&PlacedObject> = seen.unknown().filter(on_board).collect();
        let item = foreign_item(&scene).expect("the realistic scene has a foreign item");
        assert_eq!(unknown.len(), 1, "task {id}: {unknown:?}");
        assert!((unknown[0].position[0] - item.x).hypot(unknown[0].position[1] - item.y) < 0.02, "task {id}: {:?} vs {item}", unknown[0]);
        assert_eq!(unknown[0].kind, ObjectKind::Unknown);
        assert!(seen.background.flying_pixels > 0, "the structured-light frame has veil points");
    }
}

/// An L of touching cans at the back of a deep board (a row of four and
/// one in front of its first), as a fill leaves it, seen as the fill's
/// look sees it, over a dozen placements and noise seeds: the vote can
/// put one disc in the corner of the L and find room for only four
/// (the whole L was then one unknown object); every can is still found
/// on its slot.
#[test]
fn an_l_of_touching_cans_is_each_found_on_its_slot() {
    use robot_agent::devices::Site;
    use robot_agent::fetch_executor::FetchExecutor;
    use robot_agent::motion::execute::seen_at;
    use robot_sim::scene::slots_scene;
    let product = protocol::product::table_ii_products().into_iter().find(|p| p.name == "tin can").unwrap();
    let shelf = ShelfGeometry { width_m: 0.8, depth_m: 0.55, clearance_m: 0.40 };
    let goal = Arrangement { rows: Rows::FillDepth, columns: 4, row_gap: Gap::TOUCHING, column_gap: Gap::TOUCHING, ..Arrangement::default() };
    let slots = goal.slots(&product, &shelf).unwrap();
    let back = slots.iter().map(|s| s.row).max().unwrap();
    let stocked: Vec<_> = slots.iter().filter(|s| s.row == back || (s.row == back - 1 && s.column == 0)).copied().collect();
    assert_eq!(stocked.len(), 5);
    let site = Site { store: protocol::StoreId::new("s").unwrap(), shelf: protocol::ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: shelf } };
    let mut missed = Vec::new();
    for seed in 0..12 {
        let mut body = robot_sim::SimulatedFetch::at(slots_scene(&product, &shelf, &stocked, seed), site.clone(), product.clone());
        body.next_frame_seed = seed;
        let mut robot = FetchExecutor::new(body, FetchConfig::default());
        let seen = robot.look_from_front(&site, &product, &slots).unwrap();
        let found = stocked.iter().filter(|slot| seen_at(&seen, slot, &product).is_some()).count();
        if found < stocked.len() || seen.len() != stocked.len() {
            missed.push((seed, found, seen.len()));
        }
    }
    assert!(missed.is_empty(), "(seed, cans seen on their slots, objects seen) where some of the 5 were missed: {missed:?}");
}
