//! An item left in the gripper (a placement a collision stopped) goes back
//! in the tote before the next placement, instead of every later pick
//! failing with "the gripper already holds an item".

use protocol::{Arrangement, GripperState, Rows, ShelfGeometry, ShelfLocation, StoreId};
use robot_agent::devices::{GripperDriver, Occupancy, Site};
use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
use robot_agent::motion::actions::taught_goal_actions;
use robot_agent::motion::execute::{follow_plan, resolve, PlaceContext};
use robot_agent::motion::plan::{plan, PlanningWorld};
use robot_sim::scene::slots_scene;
use robot_sim::SimulatedFetch;

#[test]
fn an_item_left_in_the_gripper_goes_back_in_the_tote_before_the_next_placement() {
    let product = protocol::product::table_ii_products().into_iter().find(|p| p.name == "soda can").unwrap();
    let shelf = ShelfGeometry::default();
    let goal = Arrangement { rows: Rows::Count(1), columns: 1, ..Arrangement::default() };
    let slots = goal.slots(&product, &shelf).unwrap();
    let actions = taught_goal_actions(&product, &goal);
    let site = Site { store: StoreId::new("s").unwrap(), shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: shelf } };
    let mut scene = slots_scene(&product, &shelf, &[], 3);
    scene.pick_station = robot_agent::fetch::tote_in_base();
    let body = SimulatedFetch::at(scene, site.clone(), product.clone());
    let mut robot = FetchExecutor::new(body, FetchConfig::default());
    let context = PlaceContext { actions: &actions, product: &product, slots: &slots, seen: &[] };

    // The pick alone (the first three steps), as a placement stopped
    // after it leaves the arm: holding an item.
    let frames = robot.landmark_frames();
    let poses = resolve(&actions[0], &slots[0], &context, &frames).unwrap();
    let obstacles = robot.devices().obstacles();
    let world = PlanningWorld { obstacles: &obstacles, pick_station: frames.pick_station, shelf_rotation: frames.board.rotation };
    let start = robot.arm_start();
    let picked = plan(&start, &world, robot.ik(), &poses[..3], &product).expect("the pick plans");
    follow_plan(robot.devices_mut(), &picked).expect("the pick runs");
    assert!(robot.devices().holding(), "the pick left an item in the gripper");
    assert_eq!(robot.devices().gripper_state(), GripperState::Closed);

    let (action, _) = robot.place_one(&site, &context, &slots[0]).expect("the placement starts by putting the held item back");
    assert_eq!(action, actions[0].name);
    let body = robot.into_devices();
    assert_eq!(body.returned_to_tote, 1, "the held item went back in the tote");
    assert!(body.collisions.is_empty(), "{:?}", body.collisions);
    assert!(!body.holding());
    assert_eq!(body.scene().objects.len(), 1, "one item on the shelf, the new one");
}
