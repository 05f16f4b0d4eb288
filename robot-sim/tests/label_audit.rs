//! Items a shopper put back turned round (label to the back) stand on
//! their slot: the audit reports them as "label turned", not empty, not
//! off their slot, and only them.

use std::collections::BTreeSet;
use std::time::Duration;

use protocol::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robot_agent::devices::Site;
use robot_agent::executor::JobExecutor;
use robot_sim::scene::slots_scene;
use robot_sim::{SimWorld, SimulatedRobot};

fn site() -> Site {
    Site { store: StoreId::new("store-a").unwrap(), shelf: ShelfLocation { aisle: 1, bay: 1, board: 2, geometry: ShelfGeometry::default() } }
}

fn program(product: &Product, goal: Arrangement) -> ShelfProgram {
    ShelfProgram {
        id: ProgramId::new("labelled").unwrap(),
        version: 1,
        actions: robot_agent::motion::actions::taught_goal_actions(product, &goal),
        product: product.clone(),
        goal,
        provenance: Provenance { robot: RobotId::new("r").unwrap(), store: site().store, taught_at_ms: 0, parent_version: None },
    }
}

fn audit() -> RestockJob {
    let site = site();
    RestockJob {
        id: JobId::new("audit-1").unwrap(),
        store: site.store,
        shelf: site.shelf,
        program: ProgramRef { id: ProgramId::new("labelled").unwrap(), version: 1 },
        quantity: Quantity::Audit,
        priority: 2,
        created_ms: 0,
        not_before_ms: None,
        deadline_ms: None,
    }
}

#[test]
fn items_put_back_turned_round_are_reported_label_turned() {
    let products = protocol::product::table_ii_products();
    // Spaced a centimetre apart, as a store faces boxes, or touching.
    for (name, columns, gap, turns) in [("cereal box", 3, Gap(0.01), 1), ("toothpaste", 5, Gap::TOUCHING, 2), ("candy bag", 4, Gap::TOUCHING, 2)] {
        let product = products.iter().find(|p| p.name == name).unwrap();
        let goal = Arrangement { rows: Rows::Count(1), columns, column_gap: gap, label: LabelOrientation::Front, ..Arrangement::default() };
        let program = program(product, goal);
        let slots = program.goal.slots(product, &site().shelf.geometry).unwrap();
        let world = SimWorld::new();
        let scene = world.insert_scene(&site(), slots_scene(product, &site().shelf.geometry, &slots, 7));
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut robot = SimulatedRobot::new(Duration::ZERO, world.clone(), 3);

        let before = robot.audit(&audit(), &program).unwrap();
        assert!(before.label_turned.is_empty() && before.empty.is_empty() && before.off_slot.is_empty(), "{name}: {before:?}");

        let mut turned = BTreeSet::new();
        while turned.len() < turns {
            assert!(world.turn_round_where(&site().store, &mut rng, |_| true).is_some(), "{name}: nothing to turn");
            turned = slots
                .iter()
                .filter(|s| {
                    let scene = scene.lock().unwrap();
                    let o = scene.objects.iter().min_by(|a, b| (a.x - s.x).abs().total_cmp(&(b.x - s.x).abs())).unwrap();
                    robot_agent::perception::normalise_angle(o.theta - s.theta).abs() > 1.0
                })
                .map(|s| (s.row, s.column, s.stack))
                .collect();
        }
        let after = robot.audit(&audit(), &program).unwrap();
        let reported: BTreeSet<(u8, u8, u8)> = after.label_turned.iter().map(|s| (s.row, s.column, s.stack)).collect();
        assert_eq!(reported, turned, "{name}: {after:?}");
        assert!(after.empty.is_empty() && after.off_slot.is_empty() && after.hidden.is_empty(), "{name}: {after:?}");
        let tally = world.tally();
        assert!(tally.items_turned >= turns as u64 && tally.label_turned == turns as u64, "{name}: {tally:?}");
        assert_eq!((tally.turned_true, tally.turned_detected, tally.false_turned), (turns as u64, turns as u64, 0), "{name}: {tally:?}");
    }
}
