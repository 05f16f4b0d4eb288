//! What a robot found when it checked a taught goal with its kinematics:
//! the goal's slots on the taught shelf that none of the program's actions
//! reaches, and where each of the program's actions comes from. A program
//! is confirmed only when every slot is reached, or when the teacher saves
//! it as explicitly partial; the coordinator keeps the report beside the
//! program version (`program show`, the teach page).

use serde::{Deserialize, Serialize};

use crate::job::MAX_REASON_LEN;
use crate::validate::{bounded_len, in_range, text, Validate, ValidationError};
use crate::ShelfGeometry;

/// Slots a report names at most (a goal has at most this many slots).
pub const MAX_UNREACHED: usize = 512;

/// One of the shape library's actions a teacher adds to a program,
/// beyond those its goal gets by default (e.g. a place from the top for
/// the back rows a place from the front does not reach).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum LibraryAction {
    PlaceFront,
    PlaceTop,
    /// Released short of the left neighbour, then pushed against it.
    PushLeft,
    /// Pushed left and back into the hollow of an off-grid row.
    PushLeftBack,
}

impl LibraryAction {
    pub const ALL: [LibraryAction; 4] = [LibraryAction::PlaceFront, LibraryAction::PlaceTop, LibraryAction::PushLeft, LibraryAction::PushLeftBack];

    /// The action's name as a person reads it.
    pub fn describe(self) -> &'static str {
        match self {
            LibraryAction::PlaceFront => "place from the front",
            LibraryAction::PlaceTop => "place from the top",
            LibraryAction::PushLeft => "place, then push left against the neighbour",
            LibraryAction::PushLeftBack => "place, then push left and back into the hollow",
        }
    }
}

/// Where one of a program's actions comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum ActionSource {
    /// The product's shape library gives the goal this action by default.
    ShapeLibrary,
    /// The teacher added this library action to the program.
    AddedByTeacher,
    /// Demonstrated for the program itself (a benchmark task, an imported
    /// bundle, an earlier version).
    Demonstrated,
}

impl std::fmt::Display for ActionSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ActionSource::ShapeLibrary => "shape library (the goal's default)",
            ActionSource::AddedByTeacher => "shape library, added by the teacher",
            ActionSource::Demonstrated => "demonstrated for this program",
        })
    }
}

/// One of a program's actions by name, and where it comes from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ActionOrigin {
    pub name: String,
    pub source: ActionSource,
}

/// A goal slot that no action reaches, where it is on the shelf (m, the
/// shelf frame) and the planner's reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct UnreachedSlot {
    pub row: u8,
    pub column: u8,
    pub stack: u8,
    pub x_m: f32,
    pub y_m: f32,
    pub reason: String,
}

/// The check of a goal's slots on the taught shelf.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ReachReport {
    /// The shelf checked (the teaching session's).
    pub shelf: ShelfGeometry,
    /// The goal's slots on it.
    pub slots: u16,
    /// Those no action reaches, in filling order.
    pub unreached: Vec<UnreachedSlot>,
    /// Whether the robot has a kinematic model to check with (a simulated
    /// robot without an arm reaches every slot unchecked).
    pub checked: bool,
    /// Saved as partial by the teacher: jobs skip the unreached slots.
    pub accepted_partial: bool,
    /// The program's actions, in their order, each with where it comes
    /// from.
    pub actions: Vec<ActionOrigin>,
}

impl ReachReport {
    /// Slots some action reaches.
    pub fn reached(&self) -> usize {
        usize::from(self.slots).saturating_sub(self.unreached.len())
    }

    /// "46 of 48 slots reached (partial)" and the like.
    pub fn summary(&self) -> String {
        if !self.checked {
            return format!("{} slots, not checked (this robot has no arm model)", self.slots);
        }
        let partial = if self.accepted_partial { ", saved as partial" } else { "" };
        format!("{} of {} slots reached{partial}", self.reached(), self.slots)
    }
}

impl Validate for ReachReport {
    fn validate(&self) -> Result<(), ValidationError> {
        self.shelf.validate()?;
        bounded_len("reach.unreached", self.unreached.len(), MAX_UNREACHED.min(usize::from(self.slots)))?;
        bounded_len("reach.actions", self.actions.len(), crate::program::MAX_ACTIONS)?;
        for action in &self.actions {
            text("reach.action", &action.name, 64)?;
        }
        for slot in &self.unreached {
            in_range("reach.x_m", slot.x_m.into(), -1.0, 10.0)?;
            in_range("reach.y_m", slot.y_m.into(), -1.0, 10.0)?;
            text("reach.reason", &slot.reason, MAX_REASON_LEN)?;
        }
        Ok(())
    }
}
