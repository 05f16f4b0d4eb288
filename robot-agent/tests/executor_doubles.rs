//! The Fetch executor over test doubles of the device traits that are not
//! the simulator (this file builds without the `sim` feature): a recording
//! arm that goes where it is told, a gripper that holds what it closes on
//! at the tote, a camera that renders the board and the boxes released on
//! it analytically, and a base that reports the board frame from its
//! stance. A restocking job runs through `JobExecutor` to the end.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;
use protocol::*;
use robot_agent::devices::*;
use robot_agent::executor::JobExecutor;
use robot_agent::fetch::{tote_in_base, HeadPose, Intrinsics};
use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
use robot_agent::fill::FillLoop;
use robot_agent::motion::collision::{grasped_item_pose, gripper_in_base};
use robot_agent::motion::kinematics::{ArmJoints, READY_JOINTS};
use robot_agent::motion::plan::at_pick_station;
use robot_agent::motion::trajectory::JointTrajectory;
use robot_agent::perception::cloud::OrganizedCloud;
use robot_agent::solids::{to_f32, Solid};

const BOARD_TOP_M: f64 = 0.80;
const BOARD_THICKNESS_M: f64 = 0.02;

/// A box released on the board: its centre and size in the board frame.
#[derive(Debug, Clone, Copy)]
struct Released {
    x: f64,
    y: f64,
    size: [f64; 3],
}

/// Every device of a robot that is not the simulator.
struct Doubles {
    product: Product,
    shelf: ShelfGeometry,
    site: Option<Site>,
    stance: Stance,
    joints: ArmJoints,
    torso: f64,
    gripper: GripperState,
    holding: bool,
    head: HeadPose,
    released: Vec<Released>,
    trajectories: usize,
    frames: usize,
    looks: usize,
}

impl Doubles {
    fn new(product: Product, shelf: ShelfGeometry) -> Self {
        Doubles {
            product,
            shelf,
            site: None,
            stance: Stance { lateral_m: 0.0, distance_m: 0.7 },
            joints: READY_JOINTS,
            torso: 0.3,
            gripper: GripperState::Open,
            holding: false,
            head: HeadPose { torso_lift_m: 0.3, pan_rad: 0.0, tilt_rad: 0.0 },
            released: Vec::new(),
            trajectories: 0,
            frames: 0,
            looks: 0,
        }
    }

    /// The board frame from the stance: the board's front edge ahead, its
    /// middle `lateral_m` to the left, x along the board to the right.
    fn board(&self) -> Isometry3<f64> {
        let origin = Vector3::new(self.stance.distance_m, self.stance.lateral_m + self.shelf.width_m / 2.0, BOARD_TOP_M);
        Isometry3::from_parts(Translation3::from(origin), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2))
    }

    /// Axis-aligned boxes in the board frame (min, max): the board and the
    /// released items.
    fn boxes(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let (w, d) = (self.shelf.width_m, self.shelf.depth_m);
        let mut boxes = vec![(Vector3::new(0.0, 0.0, -BOARD_THICKNESS_M), Vector3::new(w, d, 0.0))];
        for r in &self.released {
            boxes
                .push((Vector3::new(r.x - r.size[0] / 2.0, r.y - r.size[1] / 2.0, 0.0), Vector3::new(r.x + r.size[0] / 2.0, r.y + r.size[1] / 2.0, r.size[2])));
        }
        boxes
    }
}

/// The first hit of a ray (origin `o`, direction `d`, board frame) on the
/// boxes, by the slab method.
fn first_hit(boxes: &[(Vector3<f64>, Vector3<f64>)], o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
    let mut best: Option<f64> = None;
    for (lo, hi) in boxes {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                if o[a] < lo[a] || o[a] > hi[a] {
                    t0 = f64::INFINITY;
                }
                continue;
            }
            let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t0 <= t1 && best.is_none_or(|b| t0 < b) {
            best = Some(t0);
        }
    }
    best
}

impl ArmDriver for Doubles {
    fn joints(&self) -> ArmJoints {
        self.joints
    }

    fn follow(&mut self, trajectory: &JointTrajectory) -> Result<f64, DeviceError> {
        let first = trajectory.points.first().ok_or_else(|| DeviceError::Rejected("empty trajectory".into()))?;
        if first.positions.iter().zip(&self.joints).any(|(a, b)| (a - b).abs() > 1e-3) {
            return Err(DeviceError::Rejected("the trajectory does not start at the current joints".into()));
        }
        self.joints = trajectory.points.last().expect("not empty").positions;
        self.trajectories += 1;
        Ok(trajectory.duration_s())
    }
}

impl GripperDriver for Doubles {
    fn gripper_state(&self) -> GripperState {
        self.gripper
    }

    fn holding(&self) -> bool {
        self.holding
    }

    fn gripper(&mut self, state: GripperState) -> Result<f64, DeviceError> {
        let gripper = gripper_in_base(self.torso, &self.joints);
        let item = grasped_item_pose(&gripper, &self.product, &self.board().rotation);
        match (self.gripper, state) {
            (GripperState::Open, GripperState::Closed) => self.holding = at_pick_station(&tote_in_base(), &item),
            (GripperState::Closed, GripperState::Open) if self.holding => {
                // The item lands on the board below where it was let go.
                let local = self.board().inverse() * item;
                let p = &self.product;
                self.released.push(Released { x: local.translation.x, y: local.translation.y, size: [p.width_m, p.depth_m, p.height_m] });
                self.holding = false;
            }
            _ => {}
        }
        self.gripper = state;
        Ok(1.0)
    }
}

impl TorsoDriver for Doubles {
    fn torso_lift(&self) -> f64 {
        self.torso
    }

    fn set_torso(&mut self, lift_m: f64) -> Result<f64, DeviceError> {
        let seconds = (lift_m - self.torso).abs() / 0.1;
        self.torso = lift_m;
        Ok(seconds)
    }
}

impl HeadDriver for Doubles {
    fn look_at(&mut self, target: Point3<f64>) -> Result<f64, DeviceError> {
        self.head = HeadPose::looking_at(target.coords, self.torso);
        self.looks += 1;
        Ok(0.5)
    }
}

impl DepthCamera for Doubles {
    fn capture(&mut self) -> Result<Frame, DeviceError> {
        let camera = HeadPose { torso_lift_m: self.torso, ..self.head }.depth_optical_in_base();
        let in_board = self.board().inverse() * camera;
        let k = Intrinsics::head_camera();
        let boxes = self.boxes();
        let origin = in_board.translation.vector;
        let mut points = vec![[f32::NAN; 3]; k.width * k.height];
        for v in 0..k.height {
            for u in 0..k.width {
                let ray = k.ray(u, v);
                if let Some(t) = first_hit(&boxes, &origin, &(in_board.rotation * ray)) {
                    let p = ray * t;
                    points[v * k.width + u] = [p.x as f32, p.y as f32, p.z as f32];
                }
            }
        }
        self.frames += 1;
        Ok(Frame { cloud: OrganizedCloud::new(k.width, k.height, points), camera_in_base: camera })
    }
}

impl BaseDriver for Doubles {
    fn drive_to(&mut self, site: &Site, stance: Stance) -> Result<f64, DeviceError> {
        self.site = Some(site.clone());
        let driven = (self.stance.lateral_m - stance.lateral_m).hypot(self.stance.distance_m - stance.distance_m);
        self.stance = stance;
        Ok(driven / 0.5)
    }

    fn site(&self) -> Option<&Site> {
        self.site.as_ref()
    }

    fn stance(&self) -> Stance {
        self.stance
    }

    fn board_frame(&self) -> Isometry3<f64> {
        self.board()
    }
}

impl Occupancy for Doubles {
    fn obstacles(&self) -> Obstacles {
        let board = self.board();
        let mut solids = Vec::new();
        for (i, (lo, hi)) in self.boxes().into_iter().enumerate() {
            let half = (hi - lo) / 2.0;
            let centre = board * Point3::from((lo + hi) / 2.0);
            let pose = Isometry3::from_parts(Translation3::from(centre.coords), board.rotation);
            let shape = SharedShape::cuboid(half.x as f32, half.y as f32, half.z as f32);
            solids.push(Solid { shape, pose: to_f32(&pose), object: i.checked_sub(1) });
        }
        Obstacles { solids, objects: self.released.len(), soft: Vec::new() }
    }
}

#[test]
fn a_job_runs_through_the_fetch_executor_on_devices_that_are_not_the_simulator() {
    // Table II's toothpaste, two boxes 3 cm apart (room for the fingers), placed from the front.
    let product = protocol::product::table_ii_products().into_iter().find(|p| p.name == "toothpaste").unwrap();
    let shelf = ShelfGeometry::default();
    let goal = Arrangement { rows: Rows::Count(1), columns: 2, column_gap: Gap(0.03), ..Arrangement::default() };
    let program = ShelfProgram {
        id: ProgramId::new("tea").unwrap(),
        version: 1,
        product: product.clone(),
        actions: robot_agent::motion::actions::standard_actions(&product, &goal, false, false, false),
        goal,
        provenance: Provenance { robot: RobotId::new("r").unwrap(), store: StoreId::new("s").unwrap(), taught_at_ms: 0, parent_version: None },
    };
    let job = RestockJob {
        id: JobId::new("j").unwrap(),
        store: StoreId::new("s").unwrap(),
        shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: shelf },
        program: program.reference(),
        quantity: Quantity::Fill,
        priority: 1,
        created_ms: 0,
        not_before_ms: None,
        deadline_ms: None,
    };
    let mut executor = FetchExecutor::new(Doubles::new(product.clone(), shelf), FetchConfig::default());
    let slots = executor.plan(&job, &program).expect("the empty shelf is perceived and planned");
    assert_eq!(slots.len(), 2, "{slots:?}");
    // The fill loop every path runs: each step looks, places and looks again.
    let mut fill = FillLoop::new(slots.clone());
    while !fill.is_done() {
        fill.on_step(executor.place_next(&job, &program, fill.todo())).unwrap_or_else(|e| panic!("{e}"));
    }
    assert_eq!((fill.placed, fill.retries, fill.on_slot.len()), (2, 0, 2), "each item verified by the look after it");
    let devices = executor.devices();
    assert_eq!(devices.released.len(), 2, "one item per slot");
    for (slot, item) in slots.iter().zip(&devices.released) {
        assert!((item.x - slot.x).hypot(item.y - slot.y) < 0.01, "item at ({:.3}, {:.3}) for slot ({:.3}, {:.3})", item.x, item.y, slot.x, slot.y);
    }
    assert!(devices.trajectories >= 4 && devices.frames == 5 && devices.looks == 5, "{} trajectories, {} frames", devices.trajectories, devices.frames);
    assert!(executor.plan(&job, &program).unwrap().is_empty(), "the camera shows the shelf full");
}
