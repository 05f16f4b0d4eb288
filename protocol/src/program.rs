//! Shelf programs: what was taught (goal arrangement) and how to do it
//! (demonstrated landmark-relative actions, Sec. III-E of the paper).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::arrangement::Arrangement;
use crate::ids::{ProgramId, RobotId, StoreId};
use crate::product::Product;
use crate::validate::{bounded_len, finite, in_range, text, Validate, ValidationError};
use crate::TimestampMs;

/// Most actions one program keeps (the paper keeps every demonstration and
/// picks a reachable one at run time).
pub const MAX_ACTIONS: usize = 16;
/// Most steps in one action.
pub const MAX_STEPS: usize = 64;
/// Farthest a step may be from its landmark: the Fetch's reach is ~1.1 m from
/// the shoulder, so anything beyond 2 m is a recording error.
pub const MAX_STEP_DISTANCE_M: f64 = 2.0;

/// What an end-effector pose is relative to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Landmark {
    /// The item waiting at the pick station; never shifted.
    PickStation,
    /// The shelf, at the goal slot of the item being placed: executing for
    /// another slot shifts the pose with the slot.
    Shelf,
    /// An item already on the shelf, given by its grid offset from the goal
    /// slot (e.g. column −1 is the left neighbour).
    PlacedObject { row: i8, column: i8, stack: i8 },
}

/// Gripper command at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum GripperState {
    Open,
    Closed,
}

/// The manipulation primitives of Table II; an action names those it performs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Primitive {
    Pick,
    PlaceFront,
    PlaceTop,
    PushLeft,
    PushLeftFront,
}

/// One saved demonstration pose: the gripper pose in the landmark's frame and
/// the gripper state once there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ActionStep {
    pub landmark: Landmark,
    #[cfg_attr(feature = "openapi", schema(value_type = PoseJson))]
    pub pose: Isometry3<f64>,
    pub gripper: GripperState,
}

/// How a pose (nalgebra's `Isometry3`) is written in JSON, for the API's
/// document only.
#[cfg(feature = "openapi")]
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub struct PoseJson {
    /// The unit quaternion `[i, j, k, w]`.
    rotation: Vec<f64>,
    /// `[x, y, z]` in metres.
    translation: Vec<f64>,
}

/// A demonstrated action: a sparse sequence of landmark-relative poses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Action {
    pub name: String,
    pub primitives: Vec<Primitive>,
    pub steps: Vec<ActionStep>,
}

/// Who taught a version, where and when, and which version it revises.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Provenance {
    pub robot: RobotId,
    pub store: StoreId,
    pub taught_at_ms: TimestampMs,
    pub parent_version: Option<u32>,
}

/// A taught shelf program. Versions are immutable once stored; a change is a
/// new version with `provenance.parent_version` set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfProgram {
    pub id: ProgramId,
    pub version: u32,
    pub product: Product,
    pub goal: Arrangement,
    pub actions: Vec<Action>,
    pub provenance: Provenance,
}

impl ShelfProgram {
    pub fn reference(&self) -> ProgramRef {
        ProgramRef { id: self.id.clone(), version: self.version }
    }

    /// Why a goal taught for `product` cannot become this program's next
    /// version: a program is for one product.
    pub fn refuses_revision_for(&self, product: &Product) -> Option<String> {
        (self.product != *product).then(|| format!("program {} is for {}, this session teaches {}", self.id, self.product.name, product.name))
    }
}

/// A goal confirmed in a teaching session, to be stored as program
/// `program`: its first version, or the next one of an existing program
/// for the same product.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct TaughtGoal {
    pub program: ProgramId,
    pub product: Product,
    pub goal: Arrangement,
    /// The actions of the robot that hosted the session, for a new program.
    pub actions: Vec<Action>,
    pub robot: RobotId,
    pub store: StoreId,
    /// The robot's check of the goal's slots with these actions.
    pub reach: crate::reach::ReachReport,
}

impl TaughtGoal {
    /// The program version this goal becomes after `previous` (the newest
    /// stored version of the program, if any): a revision keeps the
    /// program's own actions, which were demonstrated for it, and adds
    /// the taught ones it lacks (an action the teacher added).
    pub fn into_version(self, previous: Option<&ShelfProgram>, taught_at_ms: TimestampMs) -> ShelfProgram {
        let provenance = Provenance { robot: self.robot, store: self.store, taught_at_ms, parent_version: previous.map(|p| p.version) };
        let actions = match previous {
            None => self.actions,
            Some(p) => {
                let mut actions = p.actions.clone();
                for a in self.actions {
                    if actions.len() < MAX_ACTIONS && !actions.iter().any(|b| b.name == a.name) {
                        actions.push(a);
                    }
                }
                actions
            }
        };
        ShelfProgram { id: self.program, version: previous.map_or(1, |p| p.version + 1), product: self.product, goal: self.goal, actions, provenance }
    }
}

impl Validate for TaughtGoal {
    fn validate(&self) -> Result<(), ValidationError> {
        self.program.validate()?;
        self.product.validate()?;
        self.goal.validate()?;
        bounded_len("taught.actions", self.actions.len(), MAX_ACTIONS)?;
        self.actions.validate()?;
        self.robot.validate()?;
        self.store.validate()?;
        self.reach.validate()
    }
}

/// Addresses one version of a program.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ProgramRef {
    pub id: ProgramId,
    pub version: u32,
}

impl std::fmt::Display for ProgramRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}@v{}", self.id, self.version)
    }
}

impl Validate for ProgramRef {
    fn validate(&self) -> Result<(), ValidationError> {
        self.id.validate()?;
        if self.version == 0 {
            return Err(ValidationError::OutOfRange { field: "program.version", value: 0.0, min: 1.0, max: f64::from(u32::MAX) });
        }
        Ok(())
    }
}

impl Validate for Landmark {
    fn validate(&self) -> Result<(), ValidationError> {
        if let Landmark::PlacedObject { row, column, stack } = *self {
            // A neighbour further than the arrangement bounds cannot exist.
            in_range("landmark.row", row.into(), -12.0, 12.0)?;
            in_range("landmark.column", column.into(), -7.0, 7.0)?;
            in_range("landmark.stack", stack.into(), -5.0, 5.0)?;
            if (row, column, stack) == (0, 0, 0) {
                return Err(ValidationError::Invalid { field: "landmark", reason: "an item cannot be its own landmark (offset 0,0,0)".into() });
            }
        }
        Ok(())
    }
}

impl Validate for ActionStep {
    fn validate(&self) -> Result<(), ValidationError> {
        self.landmark.validate()?;
        let t = self.pose.translation.vector;
        for v in t.iter() {
            finite("step.pose.translation", *v)?;
        }
        if t.norm() > MAX_STEP_DISTANCE_M {
            return Err(ValidationError::OutOfRange { field: "step.pose.translation", value: t.norm(), min: 0.0, max: MAX_STEP_DISTANCE_M });
        }
        let q = self.pose.rotation.quaternion();
        for v in q.coords.iter() {
            finite("step.pose.rotation", *v)?;
        }
        let norm = q.norm();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(ValidationError::Invalid { field: "step.pose.rotation", reason: format!("quaternion norm {norm}, expected 1") });
        }
        Ok(())
    }
}

impl Validate for Action {
    fn validate(&self) -> Result<(), ValidationError> {
        text("action.name", &self.name, 64)?;
        bounded_len("action.primitives", self.primitives.len(), 8)?;
        if self.steps.is_empty() {
            return Err(ValidationError::Empty { field: "action.steps" });
        }
        bounded_len("action.steps", self.steps.len(), MAX_STEPS)?;
        self.steps.validate()
    }
}

impl Validate for Provenance {
    fn validate(&self) -> Result<(), ValidationError> {
        self.robot.validate()?;
        self.store.validate()
    }
}

impl Validate for ShelfProgram {
    fn validate(&self) -> Result<(), ValidationError> {
        self.reference().validate()?;
        self.product.validate()?;
        self.goal.validate()?;
        self.provenance.validate()?;
        bounded_len("program.actions", self.actions.len(), MAX_ACTIONS)?;
        self.actions.validate()?;
        if self.goal.stacks > 1 && !self.product.shape.stackable() {
            return Err(ValidationError::Invalid { field: "program.goal.stacks", reason: format!("{:?} products cannot be stacked", self.product.shape) });
        }
        if self.goal.layout == crate::Layout::Interleaved && self.product.shape != crate::Shape::SoftPack {
            return Err(ValidationError::Invalid { field: "program.goal.layout", reason: "only soft packs interleave".into() });
        }
        if let Some(parent) = self.provenance.parent_version {
            if parent >= self.version {
                return Err(ValidationError::Invalid {
                    field: "program.provenance.parent_version",
                    reason: format!("parent v{parent} must be older than v{}", self.version),
                });
            }
        }
        Ok(())
    }
}
