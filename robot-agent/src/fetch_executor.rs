//! The Fetch executor: a restocking job carried out through the robot's
//! device traits only (paper Sec. III-E/F). For each item: drive in front
//! of the shelf, perceive it with the head camera, take the next empty slot
//! of the goal, shift each demonstrated action to that slot's landmarks,
//! plan the reachable ones against the planning scene, pick one at random
//! (seeded) and execute it on the arm and gripper.
//!
//! The devices are the simulator's in the demo and the tests, and a real
//! robot's drivers on a Fetch; this file cannot tell which.

use nalgebra::{Isometry3, Point3};
use protocol::messages::robot_to_coordinator::{AuditFindings, SlotIndex};
use protocol::teach::Placement;
use protocol::{LabelOrientation, Landmark, Product, Quantity, RestockJob, ShelfProgram, Slot};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::devices::{DeviceError, FetchDevices, Site, Stance};
use crate::executor::{Check, ExecError, JobExecutor, Step};
use crate::motion::execute::{
    execution_ik, follow_plan, resolve, rng, seen_at, seen_on_board, slots_centre, stance_for_slot, stance_to_perceive, torso_for_board, unsupported_release,
    BoardView, LandmarkFrames, PlaceContext, PlaceError, Seen,
};
use crate::motion::ik::IkSolver;
use crate::motion::plan::{plan, put_back, tuck, ArmStart, Plan, PlanningWorld};
use crate::motion::trajectory::time_parameterize;
use crate::perception::{perceive, CloudFrame, LabelEvidence, PerceptionConfig};

/// How the executor works, beyond its devices.
#[derive(Debug, Clone)]
pub struct FetchConfig {
    /// The pick station (the robot's tote) in `base_link`.
    pub pick_station: Isometry3<f64>,
    pub perception: PerceptionConfig,
    /// Seeds of the IK restarts and of the choice among reachable actions.
    pub ik_seed: u64,
    pub choice_seed: u64,
}

impl Default for FetchConfig {
    fn default() -> Self {
        FetchConfig { pick_station: crate::fetch::tote_in_base(), perception: PerceptionConfig::default(), ik_seed: 1, choice_seed: 1 }
    }
}

/// How far the base steps aside when nothing is reachable from where it
/// stands, and how fast it drives there (for the time estimate).
pub const SIDE_STEP_M: f64 = 0.08;

/// The executor over the devices `D`.
pub struct FetchExecutor<D> {
    devices: D,
    ik: IkSolver,
    rng: ChaCha8Rng,
    config: FetchConfig,
    /// Gripper poses (`base_link`) of the last action's pick approach,
    /// which the arm reaches from the tucked pose: where the tuck may pass.
    way_home: Vec<Isometry3<f64>>,
}

impl<D: FetchDevices> FetchExecutor<D> {
    pub fn new(devices: D, config: FetchConfig) -> Self {
        FetchExecutor { devices, ik: execution_ik(config.ik_seed), rng: rng(config.choice_seed), config, way_home: Vec::new() }
    }

    pub fn devices(&self) -> &D {
        &self.devices
    }

    /// The devices back (a harness reads what happened to them).
    pub fn into_devices(self) -> D {
        self.devices
    }

    pub fn devices_mut(&mut self) -> &mut D {
        &mut self.devices
    }

    pub fn config(&self) -> &FetchConfig {
        &self.config
    }

    /// The IK solver (demonstrations plan with it too).
    pub fn ik(&mut self) -> &mut IkSolver {
        &mut self.ik
    }

    /// The arm as the next plan starts from it.
    pub fn arm_start(&self) -> ArmStart {
        let d = &self.devices;
        ArmStart { joints: d.joints(), torso_lift_m: d.torso_lift(), gripper: d.gripper_state(), holding: d.holding() }
    }

    /// Where the landmarks are from where the robot stands.
    pub fn landmark_frames(&self) -> LandmarkFrames {
        LandmarkFrames { board: self.devices.board_frame(), pick_station: self.config.pick_station }
    }

    /// Drives to `stance` at `site`, tucking the arm first when the site
    /// is another one (the arm never travels outstretched). Returns seconds.
    pub fn go_to(&mut self, site: &Site, stance: Stance, product: &Product) -> Result<f64, ExecError> {
        let mut seconds = 0.0;
        if self.devices.site().is_some_and(|at| !at.same_board(site)) {
            let waypoints = tuck(&self.arm_start(), &self.devices.obstacles(), product, &mut self.ik, &self.way_home).map_err(ExecError::Device)?;
            if !waypoints.is_empty() {
                let mut path = vec![self.devices.joints()];
                path.extend(waypoints);
                seconds += self.devices.follow(&time_parameterize(&path, 0.6, 10)).map_err(|e| ExecError::Device(e.to_string()))?;
            }
        }
        seconds += self.devices.drive_to(site, stance).map_err(|e| ExecError::Device(e.to_string()))?;
        Ok(seconds)
    }

    /// Perceives the board in front of the robot with the head camera
    /// aimed at `look_at` (shelf frame), from the perception torso height.
    pub fn perceive(&mut self, product: &Product, look_at: (f64, f64)) -> Result<Vec<Seen>, PlaceError> {
        Ok(self.view_board(product, look_at, 0.0)?.seen)
    }

    /// [`Self::perceive`], keeping where the camera saw the board's
    /// surfaces up to `height_m` above it.
    pub fn view_board(&mut self, product: &Product, look_at: (f64, f64), height_m: f64) -> Result<BoardView, PlaceError> {
        let board = self.devices.board_frame();
        let target = board * Point3::new(look_at.0, look_at.1, 0.0);
        self.devices.set_torso(crate::fetch::PERCEIVE_TORSO_M).map_err(PlaceError::Device)?;
        self.devices.look_at(target).map_err(PlaceError::Device)?;
        let frame = self.devices.capture().map_err(PlaceError::Device)?;
        let p = perceive(&frame.cloud, CloudFrame::Camera(&frame.camera_in_base), Some(product), &self.config.perception)
            .map_err(|e| PlaceError::Perception(e.to_string()))?;
        let seen = seen_on_board(&p, &board, product);
        if height_m <= 0.0 {
            return Ok(BoardView::new(seen, std::iter::empty(), &board, 0.0));
        }
        let camera = frame.camera_in_base;
        let points = frame.cloud.valid().map(|q| camera * Point3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]))).collect::<Vec<_>>();
        let mut view = BoardView::new(seen, points.into_iter(), &board, height_m);
        let inverse = board.inverse();
        view.unknown = p
            .unknown()
            .map(|o| inverse * Point3::new(o.position[0], o.position[1], o.position[2]))
            .filter(|local| (-0.05..=height_m).contains(&local.z))
            .collect();
        Ok(view)
    }

    /// Drives in front of the goal's `slots` at `site` and perceives them.
    pub fn look_from_front(&mut self, site: &Site, product: &Product, slots: &[Slot]) -> Result<Vec<Seen>, ExecError> {
        Ok(self.view_from_front(site, product, slots)?.seen)
    }

    /// [`Self::look_from_front`], keeping which slots were in view.
    pub fn view_from_front(&mut self, site: &Site, product: &Product, slots: &[Slot]) -> Result<BoardView, ExecError> {
        self.go_to(site, stance_to_perceive(site.shelf.geometry.width_m, slots), product)?;
        let tallest = slots.iter().map(|s| s.z).fold(0.0, f64::max) + product.height_m;
        self.view_board(product, slots_centre(slots), tallest + 0.05).map_err(exec_error)
    }

    /// Raises the torso to work on a board holding `stacks` of `product`.
    pub fn torso_to_work(&mut self, product: &Product, stacks: u8) -> Result<f64, ExecError> {
        let top = self.devices.board_frame().translation.z;
        self.devices.set_torso(torso_for_board(top, product, stacks)).map_err(|e| ExecError::Device(e.to_string()))
    }

    /// Plans every action of `context` at `slot` from where the robot
    /// stands: the reachable ones with their plans, and why the others
    /// are not.
    fn plan_actions(&mut self, context: &PlaceContext<'_>, slot: &Slot) -> (Vec<(String, Plan)>, Vec<String>) {
        let start = self.arm_start();
        let frames = self.landmark_frames();
        let obstacles = self.devices.obstacles();
        let world = PlanningWorld { obstacles: &obstacles, pick_station: frames.pick_station, shelf_rotation: frames.board.rotation };
        let (mut reachable, mut reasons) = (Vec::new(), Vec::new());
        for action in context.actions {
            let Some(poses) = resolve(action, slot, context, &frames) else {
                reasons.push(format!("{}: a landmark is missing", action.name));
                continue;
            };
            if let Some(why) = unsupported_release(&poses, slot, context, &frames.board) {
                reasons.push(format!("{}: {why}", action.name));
                continue;
            }
            match plan(&start, &world, &mut self.ik, &poses, context.product) {
                Ok(p) => reachable.push((action.name.clone(), p)),
                Err(reason) => reasons.push(format!("{}: {reason}", action.name)),
            }
        }
        (reachable, reasons)
    }

    /// Fills `slot`: plans every action at it, picks a reachable one at
    /// random and executes it. Where nothing is reachable from the planned
    /// stance, the robot steps aside 8 cm either way. Returns the chosen
    /// action's name and the seconds it took.
    pub fn place_one(&mut self, site: &Site, context: &PlaceContext<'_>, slot: &Slot) -> Result<(String, f64), PlaceError> {
        let stance = self.devices.stance();
        let mut seconds = self.put_back_held(context)?;
        let mut reasons = Vec::new();
        let mut reachable = Vec::new();
        for offset in [0.0, SIDE_STEP_M, -SIDE_STEP_M] {
            let step = Stance { lateral_m: stance.lateral_m + offset, ..stance };
            seconds += self.devices.drive_to(site, step).map_err(PlaceError::Device)?;
            let (found, why) = self.plan_actions(context, slot);
            reasons.extend(why);
            reachable = found;
            if !reachable.is_empty() {
                break;
            }
        }
        if reachable.is_empty() {
            self.devices.drive_to(site, stance).map_err(PlaceError::Device)?;
            // The reasons from the planned stance say most.
            reasons.truncate(context.actions.len());
            return Err(PlaceError::Unreachable { slot: *slot, reasons: reasons.join("; ") });
        }
        let (name, plan) = reachable.swap_remove(self.rng.random_range(0..reachable.len()));
        // The arm reaches the pick station from the tucked pose: a way home.
        let frames = self.landmark_frames();
        self.way_home = context
            .actions
            .iter()
            .flat_map(|a| a.steps.iter())
            .filter(|s| s.landmark == Landmark::PickStation)
            .map(|s| frames.pick_station * s.pose)
            .take(4)
            .collect();
        let moved = match follow_plan(&mut self.devices, &plan) {
            Ok((moved, _)) => moved,
            // The item is down: it counts as placed; the fault surfaces at
            // the robot's next motion or look.
            Err(e) if e.after_release => {
                tracing::warn!(row = slot.row, column = slot.column, stack = slot.stack, error = %e, "the motion after the release failed; the item is placed");
                return Ok((name, seconds));
            }
            Err(e) => {
                // An item still in the gripper would stop every later
                // placement at its pick: it goes back in the tote now.
                if let Err(why) = self.put_back_held(context) {
                    tracing::warn!(error = %why, "the item the stopped placement held is still in the gripper");
                }
                return Err(PlaceError::Driver { slot: *slot, error: e.error });
            }
        };
        Ok((name, seconds + moved + self.tuck_after_release(context.product)))
    }

    /// Puts an item the gripper still holds (its placement stopped by a
    /// collision) back in the tote by the program's pick, backwards: the
    /// arm tucks, goes above the station, opens at the grasp pose and
    /// tucks again. Nothing to do with an empty gripper. Returns seconds.
    fn put_back_held(&mut self, context: &PlaceContext<'_>) -> Result<f64, PlaceError> {
        if !self.devices.holding() {
            return Ok(0.0);
        }
        let product = context.product;
        let frames = self.landmark_frames();
        let pick =
            context.actions.first().map(|a| a.steps.iter().filter(|s| s.landmark == Landmark::PickStation).take(3).collect::<Vec<_>>()).unwrap_or_default();
        let [approach, grasp, lift] = pick[..] else {
            return Err(PlaceError::Device(DeviceError::Rejected("the gripper holds an item and the program has no pick to put it back by".into())));
        };
        let station = |step: &protocol::ActionStep| frames.pick_station * step.pose;
        let refused = |why: String| PlaceError::Device(DeviceError::Rejected(format!("the held item cannot be put back: {why}")));
        let obstacles = self.devices.obstacles();
        let mut seconds = 0.0;
        let waypoints = tuck(&self.arm_start(), &obstacles, product, &mut self.ik, &[station(lift)]).map_err(refused)?;
        if !waypoints.is_empty() {
            let mut path = vec![self.devices.joints()];
            path.extend(waypoints);
            seconds += self.devices.follow(&time_parameterize(&path, 0.6, 10)).map_err(PlaceError::Device)?;
        }
        let world = PlanningWorld { obstacles: &obstacles, pick_station: frames.pick_station, shelf_rotation: frames.board.rotation };
        let poses = [
            (station(lift), protocol::GripperState::Closed),
            (station(grasp), protocol::GripperState::Open),
            (station(approach), protocol::GripperState::Open),
        ];
        let plan = put_back(&self.arm_start(), &world, &mut self.ik, &poses, product).map_err(refused)?;
        seconds += follow_plan(&mut self.devices, &plan).map_err(|e| PlaceError::Device(e.error))?.0;
        if self.devices.holding() {
            return Err(refused("the gripper opened at the station and still holds it".into()));
        }
        tracing::info!("the item a stopped placement held is back in the tote");
        Ok(seconds + self.tuck_after_release(product))
    }

    /// Tucks the arm right after a placement, touching nothing (a sweep
    /// would push the item just released off its slot): later, from
    /// another shelf's job or after a shopper's visit, the way out may no
    /// longer be known. The item is placed either way; an arm left out is
    /// tucked before the base drives.
    fn tuck_after_release(&mut self, product: &Product) -> f64 {
        let obstacles = self.devices.obstacles();
        let waypoints = match tuck(&self.arm_start(), &obstacles, product, &mut self.ik, &self.way_home) {
            Ok(waypoints) if !waypoints.is_empty() => waypoints,
            Ok(_) => return 0.0,
            Err(reason) => {
                tracing::debug!(reason, "the arm stays out after the placement");
                return 0.0;
            }
        };
        let mut path = vec![self.devices.joints()];
        path.extend(waypoints);
        self.devices.follow(&time_parameterize(&path, 0.6, 10)).unwrap_or_else(|e| {
            tracing::warn!(error = %e, "tucking after the placement failed");
            0.0
        })
    }

    /// One step of the fill loop at `site` ([`JobExecutor::place_next`]):
    /// look; `todo[0]` seen filled is reported, not worked on; otherwise
    /// place an item there and look again to check it.
    pub fn place_next_at(&mut self, site: &Site, program: &ShelfProgram, slots: &[Slot], todo: &[Slot]) -> Result<Step, ExecError> {
        let product = &program.product;
        let Some(slot) = todo.first().copied() else { return Err(ExecError::Layout("nothing left to place".into())) };
        let seen = self.look_from_front(site, product, slots)?;
        if seen_at(&seen, &slot, product).is_some() {
            return Ok(Step::FilledMeanwhile { slot });
        }
        let action = self.place_at(site, program, slots, &seen, &slot)?;
        // The item is down: a look that fails now leaves it placed and
        // unverified (the next step's look reports the camera's fault).
        let view = match self.view_from_front(site, product, slots) {
            Ok(view) => view,
            Err(e) => {
                tracing::warn!(row = slot.row, column = slot.column, stack = slot.stack, error = %e, "the look after the placement failed; placed, not verified");
                return Ok(Step::Placed { slot, action, check: Check::Hidden });
            }
        };
        let check = if seen_at(&view.seen, &slot, product).is_some() {
            Check::OnSlot
        } else if view.off_slot(&slot, product) {
            Check::Off
        } else if view.seen_empty(&slot, product, slots) {
            Check::Empty
        } else {
            Check::Hidden
        };
        tracing::debug!(row = slot.row, column = slot.column, stack = slot.stack, ?check, "placed and looked again");
        Ok(Step::Placed { slot, action, check })
    }

    /// Works on `slot` with the shelf as `seen`: the torso to the board,
    /// the base beside the slot, then one action.
    fn place_at(&mut self, site: &Site, program: &ShelfProgram, slots: &[Slot], seen: &[Seen], slot: &Slot) -> Result<String, ExecError> {
        self.torso_to_work(&program.product, program.goal.stacks)?;
        self.go_to(site, stance_for_slot(site.shelf.geometry.width_m, slot), &program.product)?;
        let context = PlaceContext { actions: &program.actions, product: &program.product, slots, seen };
        let (action, seconds) = self.place_one(site, &context, slot).map_err(exec_error)?;
        tracing::debug!(row = slot.row, column = slot.column, stack = slot.stack, action, seconds, "placed by the arm");
        Ok(action)
    }
}

/// Where along the board's depth the head looks when teaching from a
/// shelf: the front part, where a teacher stocks first (the back is seen
/// too, unless hidden behind).
const LOOK_DEPTH: f64 = 0.3;

/// What a placement's failure tells the job: a slot no action reaches, or
/// a motion that hit something or grasped nothing, is the slot's failure;
/// a controller that refused, timed out or went away is the robot's, and
/// a camera frame that could not be read is perception's.
fn exec_error(error: PlaceError) -> ExecError {
    let slot_failure = |slot: &Slot, reason: String| ExecError::Unreachable { row: slot.row, column: slot.column, stack: slot.stack, reason };
    match error {
        PlaceError::Unreachable { ref slot, ref reasons } => slot_failure(slot, format!("no demonstrated action is reachable there ({reasons})")),
        PlaceError::Driver { slot, error: e @ (DeviceError::Collision { .. } | DeviceError::NothingToGrasp) } => slot_failure(&slot, e.to_string()),
        e @ PlaceError::Driver { .. } => ExecError::Device(e.to_string()),
        PlaceError::Device(e) => ExecError::Device(e.to_string()),
        PlaceError::Perception(why) => ExecError::Perception(why),
    }
}

/// The job's shelf location as a site the base drives to.
pub fn site_of(job: &RestockJob) -> Site {
    Site { store: job.store.clone(), shelf: job.shelf.clone() }
}

fn goal_slots(job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
    program.goal.slots(&program.product, &job.shelf.geometry).map_err(|e| ExecError::Layout(e.to_string()))
}

impl<D: FetchDevices> JobExecutor for FetchExecutor<D> {
    /// The goal's slots that perception sees empty, in filling order. A
    /// slot hidden from the camera (behind taller items) is left out: an
    /// audit does not call it missing, and a fill does not reach into it.
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        let slots = goal_slots(job, program)?;
        let view = self.view_from_front(&site_of(job), &program.product, &slots)?;
        let empty: Vec<Slot> = slots.iter().filter(|s| view.seen_empty(s, &program.product, &slots)).copied().collect();
        let hidden = slots.iter().filter(|s| seen_at(&view.seen, s, &program.product).is_none()).count() - empty.len();
        if hidden > 0 {
            tracing::debug!(job = %job.id, hidden, "goal slots out of the camera's view");
        }
        let empty = empty.into_iter();
        Ok(match job.quantity {
            Quantity::Fill | Quantity::Audit => empty.collect(),
            Quantity::Items(n) => empty.take(usize::from(n)).collect(),
        })
    }

    /// Every product on the board the robot stands at, as seen from where
    /// it stands (head aimed at the board's middle).
    fn perceive_shelf(&mut self, product: &Product) -> Result<Vec<Placement>, ExecError> {
        let Some(site) = self.devices.site().cloned() else { return Err(ExecError::Device("the robot stands at no shelf".into())) };
        let geometry = site.shelf.geometry;
        // A wide board is seen in halves (the camera's field of view is
        // about 57°), each from the perceiving stance in front of it.
        let parts = if geometry.width_m > 0.6 { vec![0.25, 0.75] } else { vec![0.5] };
        let mut seen: Vec<Seen> = Vec::new();
        for part in parts {
            let centre = Slot { row: 0, column: 0, stack: 0, x: geometry.width_m * part, y: geometry.depth_m * LOOK_DEPTH, z: 0.0, theta: 0.0 };
            self.go_to(&site, stance_to_perceive(geometry.width_m, &[centre]), product)?;
            let view = self.view_board(product, (centre.x, centre.y), 0.0).map_err(exec_error)?;
            let reach = product.width_m.min(product.depth_m) / 3.0;
            for s in view.seen {
                if !seen.iter().any(|o| o.stack == s.stack && (o.x - s.x).hypot(o.y - s.y) < reach) {
                    seen.push(s);
                }
            }
        }
        let on_board = |s: &&Seen| (0.0..=geometry.width_m).contains(&s.x) && (0.0..=geometry.depth_m).contains(&s.y);
        // An item's yaw is its label's, where that was read (a side-on
        // reading leaves the side open: square to the board).
        let yaw = |s: &Seen| s.label.filter(|l| l.evidence != LabelEvidence::Sideways).map_or(0.0, |l| l.yaw);
        Ok(seen.iter().filter(on_board).map(|s| Placement { x: s.x, y: s.y, theta: yaw(s), stack: s.stack }).collect())
    }

    /// One look from the front, compared with the goal: slots seen empty,
    /// hidden, with their item off the slot or its label turned away, and
    /// foreign objects on the board.
    fn audit(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<AuditFindings, ExecError> {
        let slots = goal_slots(job, program)?;
        let view = self.view_from_front(&site_of(job), &program.product, &slots)?;
        let product = &program.product;
        let index = |s: &Slot| SlotIndex { row: s.row, column: s.column, stack: s.stack };
        let mut findings = AuditFindings::default();
        let labels_matter = program.goal.label == LabelOrientation::Front;
        for slot in &slots {
            if view.seen_empty(slot, product, &slots) {
                findings.empty.push(index(slot));
            } else if view.off_slot(slot, product) {
                findings.off_slot.push(index(slot));
            } else {
                match seen_at(&view.seen, slot, product) {
                    None => findings.hidden.push(index(slot)),
                    Some(item) if labels_matter && item.label_turned(slot) => findings.label_turned.push(index(slot)),
                    Some(_) => {}
                }
            }
        }
        let geometry = &job.shelf.geometry;
        let on_board = |p: &&Point3<f64>| (-0.02..=geometry.width_m + 0.02).contains(&p.x) && (-0.02..=geometry.depth_m + 0.02).contains(&p.y);
        findings.foreign = u16::try_from(view.unknown.iter().filter(on_board).count()).unwrap_or(u16::MAX);
        Ok(findings)
    }

    fn reach_model(&self) -> Option<crate::reach::ReachModel> {
        Some(crate::reach::ReachModel::of(&self.config))
    }

    /// One step of the fill loop at the job's shelf.
    fn place_next(&mut self, job: &RestockJob, program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError> {
        let slots = goal_slots(job, program)?;
        self.place_next_at(&site_of(job), program, &slots, todo)
    }
}
