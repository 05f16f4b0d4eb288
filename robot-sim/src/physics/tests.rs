//! Physics saying no and yes: what the kinematic simulator cannot get
//! wrong, and this world must.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use protocol::product::table_ii_products;
use protocol::{Product, Shape};

use super::*;

fn product(name: &str) -> Product {
    table_ii_products().into_iter().find(|p| p.name == name).unwrap()
}

/// A standard board (90 × 40 cm) with its top at z = 0.
fn world_with_board() -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.add_board(&Isometry3::identity(), 0.9, 0.4, 0.02);
    world
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

/// `gripper_link` pointing along the world's +x, fingers across y.
fn side_gripper(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    at(x, y, z)
}

fn horizontal(v: &Vector3<f64>) -> f64 {
    v.xy().norm()
}

/// A cereal box held from the side, its bottom 3 cm above the board, the
/// gripper moving across the box's 7 cm depth at `speed` m/s: released on
/// the way, the fingers wide open, the gripper moving on for 0.3 s and
/// then backing out along its own axis. Returns the box's final tilt (°).
fn release_cereal_box_moving(speed: f64) -> f64 {
    let mut world = world_with_board();
    let cereal = product("cereal box");
    let centre = at(0.3, 0.05, 0.03 + cereal.height_m / 2.0);
    let box_id = world.add_item(&cereal, &centre);
    // Held 6 cm above its centre, the palm clear of its side.
    world.add_gripper(&side_gripper(0.3 - 0.045, 0.05, centre.translation.z + 0.06), cereal.depth_m / 2.0);
    world.grasp(box_id).expect("the box is between the fingers");
    let start = world.gripper_pose();
    world.start_gripper_motion(&(Translation3::new(0.0, speed * 0.5, 0.0) * start), 0.5);
    world.run_for(0.2);
    assert!((world.velocity(box_id).y - speed).abs() < 0.02, "the box moves with the gripper: {:?}", world.velocity(box_id));
    world.release();
    world.run_for(0.3);
    let back = Translation3::new(-0.15, 0.0, 0.0) * world.gripper_pose();
    world.move_gripper(&back, 0.5);
    assert!(world.settle(3.0), "the box comes to rest");
    world.tilt_rad(box_id).to_degrees()
}

#[test]
fn a_tall_box_released_high_while_moving_sideways_falls_over() {
    let tilt = release_cereal_box_moving(0.3);
    assert!(tilt > 60.0, "the box stands ({tilt:.1}° from upright)");
    // Released as high but with the gripper still, it lands upright.
    let tilt = release_cereal_box_moving(0.0);
    assert!(tilt < 5.0, "a box released from a still gripper tipped ({tilt:.1}°)");
}

#[test]
fn a_can_released_just_above_the_board_stays_upright_where_it_was_let_go() {
    let mut world = world_with_board();
    let can = product("tin can");
    let centre = at(0.3, 0.15, 0.01 + can.height_m / 2.0);
    let can_id = world.add_item(&can, &centre);
    world.add_gripper(&side_gripper(0.3, 0.15, centre.translation.z), can.width_m / 2.0);
    world.grasp(can_id).expect("the can is between the fingers");
    world.run_for(0.2);
    let let_go = world.pose(can_id);
    world.release();
    world.run_for(0.3);
    // The gripper backs away along its own axis.
    let away = Translation3::new(-0.15, 0.0, 0.0) * world.gripper_pose();
    world.move_gripper(&away, 1.0);
    assert!(world.settle(3.0), "the can comes to rest");
    let tilt = world.tilt_rad(can_id).to_degrees();
    let moved = horizontal(&(world.pose(can_id).translation.vector - let_go.translation.vector));
    assert!(tilt < 5.0, "the can tipped ({tilt:.1}°)");
    assert!(moved < 0.01, "the can moved {:.1} mm from where it was let go", moved * 1000.0);
    assert!((world.pose(can_id).translation.z - can.height_m / 2.0).abs() < 0.002, "the can stands on the board");
}

/// A can on the board pushed along +x by the closed fingers of a gripper
/// pointing into the shelf (+y), the fingers' far edge `offset` m from the
/// can's centre line; returns the can's displacement.
fn push_can(tip_offset_m: f64) -> Vector3<f64> {
    let mut world = world_with_board();
    let can = product("tin can");
    let start = at(0.3, 0.2, can.height_m / 2.0);
    let can_id = world.add_item(&can, &start);
    world.settle(1.0);
    let start = world.pose(can_id).translation.vector;
    // Pointing +y: the fingers (x of gripper_link from -6.5 to +2.5 cm)
    // span the world's y up to the fingertip at y = gripper + 2.5 cm.
    let pointing_in = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    let tip_y = start.y + tip_offset_m;
    let from = Isometry3::from_parts(Translation3::new(start.x - 0.0375 - 0.03, tip_y - 0.025, 0.04), pointing_in);
    world.add_gripper(&from, 0.0);
    world.move_gripper(&(Translation3::new(0.12, 0.0, 0.0) * from), 2.0);
    world.settle(3.0);
    world.pose(can_id).translation.vector - start
}

#[test]
fn a_can_pushed_off_its_centre_line_turns_away_from_the_push() {
    // On the centre line (the fingers cover it): the can goes straight.
    let straight = push_can(0.03);
    assert!(straight.x > 0.03, "the push moved the can {straight:?}");
    let straight_angle = straight.y.atan2(straight.x).to_degrees();
    assert!(straight_angle.abs() < 5.0, "a centred push turned the can {straight_angle:.1}°");
    // The fingertip 2 cm short of the centre line: the can slides off it,
    // away from the push direction (to +y).
    let off = push_can(-0.02);
    let off_angle = off.y.atan2(off.x).to_degrees();
    assert!(off.norm() > 0.01, "the push moved the can {off:?}");
    assert!(off_angle > 10.0, "an off-centre push moved the can {off_angle:.1}° from its direction ({off:?})");
}

/// A box of `mass_kg` standing on the board, grasped from the side and
/// lifted 10 cm: returns how high it rose and whether it slipped out.
fn lift(mass_kg: f64) -> (f64, bool) {
    let mut world = world_with_board();
    let sack = Product { name: "sack".into(), shape: Shape::Box, width_m: 0.1, depth_m: 0.06, height_m: 0.15 };
    let material = Material { mass_kg, ..Material::of(&sack) };
    let id = world.add_item_of(&sack, material, &at(0.3, 0.2, sack.height_m / 2.0));
    world.settle(1.0);
    let rest_z = world.pose(id).translation.z;
    world.add_gripper(&side_gripper(0.3 - 0.045, 0.2, rest_z + 0.03), 0.03);
    world.grasp(id).expect("the box is between the fingers");
    let up = Translation3::new(0.0, 0.0, 0.1) * world.gripper_pose();
    world.move_gripper(&up, 1.0);
    world.run_for(0.5);
    (world.pose(id).translation.z - rest_z, world.slipped().contains(&id))
}

#[test]
fn an_item_heavier_than_the_grasp_holds_slips_out() {
    let material = Material::of(&Product { name: "sack".into(), shape: Shape::Box, width_m: 0.1, depth_m: 0.06, height_m: 0.15 });
    // 2 × 0.5 × 60 N = 60 N hold 6.1 kg.
    let limit_kg = material.grasp_limit_n() / 9.81;
    let (rose, slipped) = lift(limit_kg * 0.5);
    assert!(!slipped && (rose - 0.1).abs() < 0.01, "a light box rose {rose:.3} m (slipped: {slipped})");
    let (rose, slipped) = lift(limit_kg * 1.3);
    assert!(slipped, "a box 30% over the grasp's limit stayed in the grasp (rose {rose:.3} m)");
    assert!(rose < 0.02, "a box too heavy to hold rose {rose:.3} m");
}

#[test]
fn the_same_calls_give_the_same_motion() {
    let run = || push_can(-0.02);
    assert_eq!(run(), run());
}

#[test]
fn time_shorter_than_a_step_is_carried_not_lost() {
    // A path cut into pieces a quarter of a step long: every fourth call
    // steps, and the gripper keeps up with the arm.
    let mut world = world_with_board();
    world.add_gripper(&side_gripper(0.3, 0.2, 0.2), 0.03);
    let start = world.gripper_pose();
    let quarter = TIME_STEP_S / 4.0;
    for k in 1..=400 {
        world.start_gripper_motion(&(Translation3::new(0.0, 0.0001 * f64::from(k), 0.0) * start), quarter);
        world.run_for(quarter);
    }
    assert!((world.time_s - 100.0 * TIME_STEP_S).abs() < 1e-9, "100 steps in 400 quarter steps, not {}", world.time_s / TIME_STEP_S);
    let lag = 0.04 - (world.gripper_pose().translation.y - start.translation.y);
    assert!(lag.abs() < 0.0005, "the gripper lags the arm by {lag:.4} m");
}
