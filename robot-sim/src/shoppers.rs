//! Shoppers, and the simulator's own account of what audits should see.
//!
//! A shopper takes the top item of the front-most stack of a column, at
//! random among all such items on the store's shelves (board 0 of each
//! scene, and the shortcut robots' shelves): shelves deplete from the
//! front, as they do in a store. When a robot audits a shelf, the simulator
//! notes which goal slots are truly empty at that moment beside the ones
//! the robot's perception reported, so a run can state how well audits
//! find what shoppers took.

use std::collections::BTreeSet;

use protocol::messages::robot_to_coordinator::AuditFindings;
use protocol::{LabelOrientation, Quantity, RestockJob, ShelfProgram, Slot, StoreId};
use rand::Rng;
use robot_agent::perception::looks::{look_of, LabelFace};
use serde::Serialize;

use super::world::{lock, ShelfKey, SimWorld};

/// Counts over a run; every field only grows.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct StoreTally {
    /// Items shoppers took.
    pub items_taken: u64,
    /// Audits whose truth was recorded.
    pub audits: u64,
    /// Goal slots those audits covered.
    pub slots_audited: u64,
    /// Goal slots a shopper changed while the robot looked (not scored).
    pub changed_while_audited: u64,
    /// Goal slots empty in the simulator at each audit.
    pub missing_true: u64,
    /// Of those, the ones the robot reported empty.
    pub missing_detected: u64,
    /// Of those, the ones the robot said it could not see (behind the
    /// items in front): not claimed filled, not found missing either.
    pub missing_hidden: u64,
    /// Slots reported empty that held their item.
    pub false_missing: u64,
    /// Slots the robots could not see, items they saw off their slot, and
    /// objects that were not the product, over all audits.
    pub hidden: u64,
    pub off_slot: u64,
    pub foreign: u64,
    /// Items shoppers put back turned round, and the slots audits
    /// reported with the label turned away.
    pub items_turned: u64,
    pub label_turned: u64,
    /// Goal slots whose item truly stood turned away (more than 45°) at an
    /// audit, where the goal's label faces the aisle; of those, the ones
    /// the robot reported; and slots reported turned that were not.
    pub turned_true: u64,
    pub turned_detected: u64,
    pub false_turned: u64,
}

impl StoreTally {
    /// `missing_detected / missing_true` (1 when nothing was missing).
    pub fn detection_rate(&self) -> f64 {
        if self.missing_true == 0 {
            1.0
        } else {
            self.missing_detected as f64 / self.missing_true as f64
        }
    }

    /// `missing_detected` over the missing slots the camera could see
    /// (1 when none was visible): the perception's recall, apart from
    /// occlusion, which `missing_hidden` counts.
    pub fn visible_detection_rate(&self) -> f64 {
        let visible = self.missing_true.saturating_sub(self.missing_hidden);
        if visible == 0 {
            1.0
        } else {
            self.missing_detected as f64 / visible as f64
        }
    }

    /// `false_missing` as a share of the slots audited.
    pub fn false_missing_rate(&self) -> f64 {
        if self.slots_audited == 0 {
            0.0
        } else {
            self.false_missing as f64 / self.slots_audited as f64
        }
    }
}

/// An item a shopper took.
#[derive(Debug, Clone, PartialEq)]
pub struct Taken {
    pub shelf: ShelfKey,
    pub product: String,
}

/// A goal slot's grid index.
pub type Index = (u8, u8, u8);

fn index(slot: &Slot) -> Index {
    (slot.row, slot.column, slot.stack)
}

impl SimWorld {
    /// One shopper in `store` takes a random item from the front;
    /// `None` when the store's shelves are bare.
    pub fn shop(&self, store: &StoreId, rng: &mut impl Rng) -> Option<Taken> {
        self.shop_where(store, rng, |_| true)
    }

    /// [`Self::shop`] on the shelves `open` lets shoppers reach (not those
    /// a robot is working at, say).
    pub fn shop_where(&self, store: &StoreId, rng: &mut impl Rng, open: impl Fn(&ShelfKey) -> bool) -> Option<Taken> {
        let scenes: Vec<_> = lock(&self.scenes).iter().filter(|(k, _)| &k.0 == store && open(k)).map(|(k, s)| (k.clone(), s.clone())).collect();
        let mut guards: Vec<_> = scenes.iter().map(|(key, scene)| (key, lock(scene))).collect();
        let in_scenes: Vec<(usize, usize)> =
            guards.iter().enumerate().flat_map(|(g, (_, scene))| scene.shopper_items(0).into_iter().map(move |i| (g, i))).collect();
        let mut shortcut = self.shelves();
        let mut on_shortcut: Vec<(ShelfKey, Index)> = Vec::new();
        for (key, contents) in shortcut.iter().filter(|(k, _)| &k.0 == store && open(k)) {
            let front = |c: u8| contents.keys().filter(|k| k.1 == c).map(|k| k.0).min();
            let tops = contents.keys().filter(|&&(r, c, s)| !contents.contains_key(&(r, c, s + 1)) && front(c) == Some(r));
            on_shortcut.extend(tops.map(|&at| (key.clone(), at)));
        }
        let total = in_scenes.len() + on_shortcut.len();
        if total == 0 {
            return None;
        }
        let pick = rng.random_range(0..total);
        let taken = if let Some(&(g, i)) = in_scenes.get(pick) {
            let (key, scene) = &mut guards[g];
            let object = scene.objects.remove(i);
            Taken { shelf: (*key).clone(), product: object.product.name }
        } else {
            let (key, at) = on_shortcut.swap_remove(pick - in_scenes.len());
            if let Some(contents) = shortcut.get_mut(&key) {
                contents.remove(&at);
            }
            Taken { shelf: key, product: "item".into() }
        };
        lock(&self.tally).items_taken += 1;
        Some(taken)
    }

    /// The goal slots of `job`'s shelf truly filled now, by the rule the
    /// robot's perception applies (the program's product at the slot's
    /// stack level, within a third of its footprint), on true positions;
    /// `None` unless `job` is an audit.
    pub fn audit_truth(&self, job: &RestockJob, program: &ShelfProgram) -> Option<BTreeSet<Index>> {
        if job.quantity != Quantity::Audit {
            return None;
        }
        let goal = program.goal.slots(&program.product, &job.shelf.geometry).ok()?;
        let key = (job.store.clone(), job.shelf.aisle, job.shelf.bay, job.shelf.board);
        let scene = lock(&self.scenes).get(&key).cloned();
        Some(match scene {
            Some(scene) => {
                let scene = lock(&scene);
                let reach = program.product.width_m.min(program.product.depth_m) / 3.0;
                let filled = |slot: &&Slot| {
                    scene
                        .objects
                        .iter()
                        .any(|o| o.board == 0 && o.stack == slot.stack && o.product.name == program.product.name && (o.x - slot.x).hypot(o.y - slot.y) < reach)
                };
                goal.iter().filter(filled).map(index).collect()
            }
            None => self.shelves().get(&key).map(|c| c.keys().copied().collect()).unwrap_or_default(),
        })
    }

    /// Scores an audit of `job`: `before` is [`Self::audit_truth`] from
    /// before the robot looked, `reported` the slots it found empty. Slots
    /// a shopper changed while the robot looked are left out.
    pub fn record_audit(&self, job: &RestockJob, program: &ShelfProgram, before: BTreeSet<Index>, findings: &AuditFindings) {
        let (Some(after), Ok(goal)) = (self.audit_truth(job, program), program.goal.slots(&program.product, &job.shelf.geometry)) else { return };
        let reported: BTreeSet<Index> = findings.empty.iter().map(|s| (s.row, s.column, s.stack)).collect();
        for slot in goal.iter().filter(|s| reported.contains(&index(s)) && after.contains(&index(s))) {
            tracing::info!(shelf = ?(job.shelf.aisle, job.shelf.bay), slot = ?index(slot), nearest_m = self.nearest_offset(job, slot), "reported empty, truly filled");
        }
        let steady: Vec<Index> = goal.iter().map(index).filter(|i| before.contains(i) == after.contains(i)).collect();
        let truly_empty: BTreeSet<Index> = steady.iter().copied().filter(|i| !after.contains(i)).collect();
        let mut tally = lock(&self.tally);
        tally.audits += 1;
        tally.slots_audited += steady.len() as u64;
        tally.changed_while_audited += (goal.len() - steady.len()) as u64;
        tally.missing_true += truly_empty.len() as u64;
        tally.missing_detected += truly_empty.intersection(&reported).count() as u64;
        tally.missing_hidden += findings.hidden.iter().filter(|s| truly_empty.contains(&(s.row, s.column, s.stack))).count() as u64;
        tally.false_missing += steady.iter().filter(|i| reported.contains(i) && !truly_empty.contains(i)).count() as u64;
        tally.hidden += findings.hidden.len() as u64;
        tally.off_slot += findings.off_slot.len() as u64;
        tally.foreign += u64::from(findings.foreign);
        tally.label_turned += findings.label_turned.len() as u64;
        let turned = self.turned_truth(job, program, &goal);
        let reported: BTreeSet<Index> = findings.label_turned.iter().map(|s| (s.row, s.column, s.stack)).collect();
        for slot in turned.difference(&reported) {
            tracing::info!(shelf = ?(job.shelf.aisle, job.shelf.bay), slot = ?slot, findings = ?findings, "turned away, not reported");
        }
        tally.turned_true += turned.len() as u64;
        tally.turned_detected += turned.intersection(&reported).count() as u64;
        tally.false_turned += reported.difference(&turned).count() as u64;
    }

    /// The goal slots of `job`'s shelf whose item stands turned away from
    /// the slot's yaw by more than 45°, when the goal's label faces the
    /// aisle and the product's label is on one face (none otherwise).
    fn turned_truth(&self, job: &RestockJob, program: &ShelfProgram, goal: &[Slot]) -> BTreeSet<Index> {
        let labelled = look_of(&program.product).is_some_and(|l| l.face == LabelFace::Front);
        if program.goal.label != LabelOrientation::Front || !labelled {
            return BTreeSet::new();
        }
        let key = (job.store.clone(), job.shelf.aisle, job.shelf.bay, job.shelf.board);
        let Some(scene) = lock(&self.scenes).get(&key).cloned() else { return BTreeSet::new() };
        let scene = lock(&scene);
        let reach = program.product.width_m.min(program.product.depth_m) / 3.0;
        let turned = |slot: &&Slot| {
            scene.objects.iter().any(|o| {
                o.board == 0
                    && o.stack == slot.stack
                    && o.product.name == program.product.name
                    && (o.x - slot.x).hypot(o.y - slot.y) < reach
                    && robot_agent::perception::normalise_angle(o.theta - slot.theta).abs() > std::f64::consts::FRAC_PI_4
            })
        };
        goal.iter().filter(turned).map(index).collect()
    }

    /// One shopper in `store` picks up an item from the front of a shelf
    /// `open` lets them reach, looks at it and puts it back turned round,
    /// its label to the back. Only products with a label on one face
    /// count; `None` when no shelf holds one.
    pub fn turn_round_where(&self, store: &StoreId, rng: &mut impl Rng, open: impl Fn(&ShelfKey) -> bool) -> Option<ShelfKey> {
        let scenes: Vec<_> = lock(&self.scenes).iter().filter(|(k, _)| &k.0 == store && open(k)).map(|(k, s)| (k.clone(), s.clone())).collect();
        let mut guards: Vec<_> = scenes.iter().map(|(key, scene)| (key, lock(scene))).collect();
        let labelled = |o: &crate::scene::SceneObject| look_of(&o.product).is_some_and(|l| l.face == LabelFace::Front);
        let items: Vec<(usize, usize)> = guards
            .iter()
            .enumerate()
            .flat_map(|(g, (_, scene))| scene.shopper_items(0).into_iter().filter(|&i| labelled(&scene.objects[i])).map(move |i| (g, i)))
            .collect();
        if items.is_empty() {
            return None;
        }
        let (g, i) = items[rng.random_range(0..items.len())];
        let (key, scene) = &mut guards[g];
        let object = &mut scene.objects[i];
        object.theta = robot_agent::perception::normalise_angle(object.theta + std::f64::consts::PI);
        lock(&self.tally).items_turned += 1;
        Some((*key).clone())
    }

    /// How far the nearest object at `slot`'s stack level stands from it.
    fn nearest_offset(&self, job: &RestockJob, slot: &Slot) -> f64 {
        let key = (job.store.clone(), job.shelf.aisle, job.shelf.bay, job.shelf.board);
        let Some(scene) = lock(&self.scenes).get(&key).cloned() else { return f64::NAN };
        let scene = lock(&scene);
        scene.objects.iter().filter(|o| o.stack == slot.stack).map(|o| (o.x - slot.x).hypot(o.y - slot.y)).fold(f64::INFINITY, f64::min)
    }

    /// The counts so far.
    pub fn tally(&self) -> StoreTally {
        lock(&self.tally).clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::slots_scene;
    use crate::{demo_tin_cans, SimulatedRobot};
    use protocol::messages::robot_to_coordinator::SlotIndex;
    use protocol::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use robot_agent::devices::Site;
    use robot_agent::executor::JobExecutor;
    use std::time::Duration;

    fn site() -> Site {
        Site { store: StoreId::new("store-a").unwrap(), shelf: ShelfLocation { aisle: 1, bay: 1, board: 2, geometry: ShelfGeometry::default() } }
    }

    fn program() -> ShelfProgram {
        let product = Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap();
        let goal = demo_tin_cans();
        ShelfProgram {
            id: ProgramId::new("tin-cans").unwrap(),
            version: 1,
            actions: robot_agent::motion::actions::standard_actions(&product, &goal, false, true, false),
            product,
            goal,
            provenance: Provenance { robot: RobotId::new("r").unwrap(), store: StoreId::new("store-a").unwrap(), taught_at_ms: 0, parent_version: None },
        }
    }

    fn audit() -> RestockJob {
        let site = site();
        RestockJob {
            id: JobId::new("audit-1").unwrap(),
            store: site.store,
            shelf: site.shelf,
            program: ProgramRef { id: ProgramId::new("tin-cans").unwrap(), version: 1 },
            quantity: Quantity::Audit,
            priority: 2,
            created_ms: 0,
            not_before_ms: None,
            deadline_ms: None,
        }
    }

    /// A full shelf of the demo's cans in `world`.
    fn stocked(world: &SimWorld) {
        let program = program();
        let slots = program.goal.slots(&program.product, &site().shelf.geometry).unwrap();
        world.insert_scene(&site(), slots_scene(&program.product, &site().shelf.geometry, &slots, 3));
    }

    /// Cans taken from the tops of stacks deep in the shelf, behind full
    /// stacks: the camera cannot see those slots, so the audit calls none
    /// of the cans still standing missing (it reported six before it knew
    /// what it could see), and finds the gaps it can see.
    #[test]
    fn slots_hidden_behind_full_stacks_are_not_called_missing() {
        let program = program();
        let slots = program.goal.slots(&program.product, &site().shelf.geometry).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let tops: Vec<_> = slots.iter().filter(|s| s.stack == 1).map(index).collect();
        let gone: BTreeSet<Index> = (0..8).map(|_| tops[rng.random_range(0..tops.len())]).collect();
        let left: Vec<Slot> = slots.iter().filter(|s| !gone.contains(&index(s))).copied().collect();
        let world = SimWorld::new();
        world.insert_scene(&site(), slots_scene(&program.product, &site().shelf.geometry, &left, 4));
        let mut robot = SimulatedRobot::new(Duration::ZERO, world.clone(), 2);
        let findings = robot.audit(&audit(), &program).unwrap();
        assert!(!findings.hidden.is_empty(), "{findings:?}");
        let tally = world.tally();
        assert_eq!(tally.false_missing, 0, "{tally:?}");
        assert_eq!(tally.missing_true, gone.len() as u64);
        assert!(tally.missing_detected >= 1, "the front gaps are in view: {tally:?}");
        eprintln!("hidden-slot audit: {tally:?}");
    }

    /// The audit of a scene of the cans in `rows` plus `extra` (product,
    /// x, y) on the board, and the simulator's tally.
    fn audit_scene(rows: std::ops::RangeInclusive<u8>, extra: &[(Product, f64, f64)]) -> (AuditFindings, StoreTally) {
        let program = program();
        let geometry = site().shelf.geometry;
        let slots = program.goal.slots(&program.product, &geometry).unwrap();
        let kept: Vec<Slot> = slots.iter().filter(|s| rows.contains(&s.row)).copied().collect();
        let mut scene = slots_scene(&program.product, &geometry, &kept, 5);
        for (product, x, y) in extra {
            scene.place(product, 0, *x, *y, 0.3);
        }
        let world = SimWorld::new();
        world.insert_scene(&site(), scene);
        let mut robot = SimulatedRobot::new(Duration::ZERO, world.clone(), 6);
        (robot.audit(&audit(), &program).unwrap(), world.tally())
    }

    /// A can pushed 3.5 cm off its slot is reported off the slot, and
    /// neither its slot nor the next is called empty (a fill would hit it).
    #[test]
    fn an_audit_reports_items_off_their_slot() {
        let (x, y) = (0.0375 + 0.035, 0.0375);
        let (findings, tally) = audit_scene(1..=4, &[(program().product, x, y)]);
        let at = |column: u8| SlotIndex { row: 0, column, stack: 0 };
        assert!(findings.off_slot.contains(&at(0)), "{findings:?}");
        assert!(!findings.empty.contains(&at(0)) && !findings.empty.contains(&at(1)), "a pushed can's slots called empty: {findings:?}");
        assert_eq!(tally.false_missing, 0, "{tally:?}");
    }

    /// A sponge left on the board is counted as foreign. It stands apart
    /// from the cans: perception cannot split a foreign item from products
    /// it touches (or seems to touch, from the camera).
    #[test]
    fn an_audit_counts_foreign_objects() {
        let sponge = Product::new("sponge", Shape::Box, 0.06, 0.045, 0.06).unwrap();
        let (findings, _) = audit_scene(3..=4, &[(sponge, 0.19, 0.033)]);
        assert_eq!(findings.foreign, 1, "{findings:?}");
        let (clean, _) = audit_scene(3..=4, &[]);
        assert_eq!(clean.foreign, 0, "{clean:?}");
    }

    #[test]
    fn shoppers_take_from_the_front_top_and_stop_at_a_bare_shelf() {
        let world = SimWorld::new();
        stocked(&world);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let other = StoreId::new("store-b").unwrap();
        assert_eq!(world.shop(&other, &mut rng), None, "no shelf in that store");
        for taken in 1..=30 {
            let item = world.shop(&site().store, &mut rng).expect("an item is left");
            assert_eq!(item.product, "tin can");
            let scene = world.scene_at(&site());
            let scene = lock(&scene);
            assert_eq!(scene.objects.len(), 30 - taken);
            for upper in scene.objects.iter().filter(|o| o.stack == 1) {
                let supported = scene.objects.iter().any(|o| o.stack == 0 && (o.x - upper.x).hypot(o.y - upper.y) < 0.01);
                assert!(supported, "a can was pulled from under another");
            }
            // Only the front-most stack of a column is ever short.
            for o in scene.objects.iter().filter(|o| o.stack == 0) {
                let same_column = |f: &&crate::scene::SceneObject| (f.x - o.x).abs() < 0.01;
                let behind_another = scene.objects.iter().filter(same_column).any(|f| f.y < o.y - 0.05);
                let full = scene.objects.iter().filter(same_column).any(|f| f.stack == 1 && (f.y - o.y).abs() < 0.01);
                assert!(!behind_another || full, "a can was taken from behind another: {:?} after {taken}", (o.x, o.y));
            }
        }
        assert_eq!(world.shop(&site().store, &mut rng), None);
        assert_eq!(world.tally().items_taken, 30);
    }

    /// The robot's audit of a shelf shoppers depleted, scored against the
    /// simulator's truth: every empty slot found, none invented.
    #[test]
    fn an_audit_finds_what_shoppers_took() {
        let world = SimWorld::new();
        stocked(&world);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..11 {
            world.shop(&site().store, &mut rng).unwrap();
        }
        let mut robot = SimulatedRobot::new(Duration::ZERO, world.clone(), 5);
        robot.body_mut().noise = crate::sensor::DepthNoise::realistic();
        let findings = robot.audit(&audit(), &program()).unwrap();
        let empty = findings.empty.clone();
        let tally = world.tally();
        assert_eq!((tally.audits, tally.slots_audited, tally.missing_true), (1, 30, 11), "{tally:?}");
        assert_eq!((tally.missing_detected, tally.false_missing), (11, 0), "{tally:?}; reported {empty:?}");
        assert_eq!(empty.len(), 11);
        // Slots whose truth changed while the robot looked are not scored:
        // here every filled one, had the shelf been bare before the look.
        world.record_audit(&audit(), &program(), BTreeSet::new(), &findings);
        let again = world.tally();
        assert_eq!((again.slots_audited - tally.slots_audited, again.changed_while_audited), (11, 19));
        assert_eq!((again.missing_detected - tally.missing_detected, again.false_missing), (11, 0));
    }
}
