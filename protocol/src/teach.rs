//! The teaching vocabulary shared by the robot's teaching session (which
//! does the inference), the coordinator (which forwards the dashboard's
//! steps to the robot) and the dashboard (Fig. 7: drag and drop, drop-downs,
//! four suggestions, confirm).
//!
//! The inference itself lives in the `goal-inference` crate; these are only
//! the values that cross process boundaries: placements, the estimate τ_M,
//! the user's specifications and the view returned after each step.

use serde::{Deserialize, Serialize};

use crate::arrangement::{Arrangement, Layout, MAX_COLUMNS, MAX_STACKS};
use crate::validate::{bounded_len, in_range, Validate, ValidationError};

/// Suggestions shown to the user (the paper's interface shows four).
pub const SUGGESTIONS: usize = 4;

/// How much of its arrangement a shelf the robot perceives holds, as the
/// user says: a full shelf's counts are the arrangement's (they become
/// specifications); a partly stocked one only demonstrates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Stocking {
    /// Every slot is filled: the counts seen are the arrangement's.
    Full,
    /// Some slots are filled: the suggestions complete them.
    #[default]
    Partial,
}
/// Most objects one demonstration may hold (a full 12 × 7 × 5 shelf).
pub const MAX_PLACEMENTS: usize = 420;

/// The paper's n: one row, or as many as the shelf's depth holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum RowClass {
    One,
    Fill,
}

/// The paper's binary gap d: 0 touching, 1 spaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum GapClass {
    Touching,
    Spaced,
}

impl std::fmt::Display for RowClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RowClass::One => "one row",
            RowClass::Fill => "rows filling the depth",
        })
    }
}

impl std::fmt::Display for GapClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GapClass::Touching => "touching",
            GapClass::Spaced => "spaced",
        })
    }
}

impl std::fmt::Display for GapObservation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({:.1} mm on average over {} pair{})", self.class, self.mean_m * 1000.0, self.pairs, if self.pairs == 1 { "" } else { "s" })
    }
}

/// `text`, or `none` for a quantity not observed (yet).
pub fn or_none<T: std::fmt::Display>(value: Option<T>) -> String {
    value.map_or_else(|| "none".to_string(), |v| v.to_string())
}

/// One placed object in the shelf frame: centre x (across, from the left
/// edge), y (depth, from the front edge), yaw θ, and stack level (0 on the
/// board).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Placement {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub stack: u8,
}

impl Validate for Placement {
    fn validate(&self) -> Result<(), ValidationError> {
        in_range("placement.x", self.x, -10.0, 10.0)?;
        in_range("placement.y", self.y, -10.0, 10.0)?;
        in_range("placement.theta", self.theta, -10.0, 10.0)?;
        in_range("placement.stack", self.stack.into(), 0.0, f64::from(MAX_STACKS - 1))
    }
}

/// The measured gap between neighbours in one direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct GapObservation {
    /// Majority class over neighbour pairs.
    pub class: GapClass,
    /// Mean gap in metres (negative: overlap).
    pub mean_m: f64,
    /// Neighbour pairs measured.
    pub pairs: u16,
}

/// τ_M: what the placed objects show so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Observation {
    pub objects: u16,
    /// Alignment groups in depth (0 with no objects).
    pub rows: u8,
    /// Alignment groups across (after folding off-grid rows).
    pub columns: u8,
    pub stacks: u8,
    pub row_gap: Option<GapObservation>,
    pub column_gap: Option<GapObservation>,
    /// `None` until there are neighbours in two rows (or overlapping items).
    pub layout: Option<Layout>,
}

/// Direct specifications (hard constraints) and what the product allows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Constraints {
    pub rows: Option<RowClass>,
    pub columns: Option<u8>,
    pub stacks: Option<u8>,
    pub row_gap: Option<GapClass>,
    pub column_gap: Option<GapClass>,
    pub layout: Option<Layout>,
    /// False for products that cannot be stacked (Fig. 2): only s = 1.
    pub stackable: bool,
}

impl Default for Constraints {
    fn default() -> Self {
        Constraints { rows: None, columns: None, stacks: None, row_gap: None, column_gap: None, layout: None, stackable: true }
    }
}

/// A parameter the user can specify.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Parameter {
    Rows,
    Columns,
    Stacks,
    RowGap,
    ColumnGap,
    Layout,
}

/// A specified value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Value {
    Rows(RowClass),
    Count(u8),
    Gap(GapClass),
    Layout(Layout),
}

impl Value {
    /// Whether this value is of the kind `parameter` takes, within bounds.
    pub fn check_for(&self, parameter: Parameter) -> Result<(), ValidationError> {
        let mismatch = || ValidationError::Invalid { field: "value", reason: format!("{self:?} is not a value for {parameter:?}") };
        match (parameter, self) {
            (Parameter::Rows, Value::Rows(_)) => Ok(()),
            (Parameter::Columns, Value::Count(n)) => in_range("columns", (*n).into(), 1.0, MAX_COLUMNS.into()),
            (Parameter::Stacks, Value::Count(n)) => in_range("stacks", (*n).into(), 1.0, MAX_STACKS.into()),
            (Parameter::RowGap | Parameter::ColumnGap, Value::Gap(_)) => Ok(()),
            (Parameter::Layout, Value::Layout(_)) => Ok(()),
            _ => Err(mismatch()),
        }
    }
}

/// One of the ranked arrangements offered for selection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct TeachSuggestion {
    pub arrangement: Arrangement,
    pub probability: f64,
}

/// What the user sees after each step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct TeachView {
    /// The estimate τ_M from the placements so far.
    pub observation: Observation,
    /// The user's specifications.
    pub constraints: Constraints,
    /// The most likely arrangements, best first (at most [`SUGGESTIONS`]).
    pub suggestions: Vec<TeachSuggestion>,
    /// Parameters on which the consistent arrangements still disagree.
    pub ambiguous: Vec<Parameter>,
    /// Arrangements still consistent.
    pub remaining: u32,
    /// Actions taken so far (demonstrations, specifications, selections).
    pub steps: u32,
    /// The demonstrated placements, in order.
    pub placements: Vec<Placement>,
    /// The goal, once confirmed.
    pub confirmed: Option<Arrangement>,
}

impl Validate for TeachView {
    fn validate(&self) -> Result<(), ValidationError> {
        bounded_len("view.suggestions", self.suggestions.len(), SUGGESTIONS)?;
        bounded_len("view.placements", self.placements.len(), MAX_PLACEMENTS)?;
        bounded_len("view.ambiguous", self.ambiguous.len(), 6)?;
        for s in &self.suggestions {
            s.arrangement.validate()?;
            in_range("view.probability", s.probability, 0.0, 1.0)?;
        }
        if let Some(goal) = &self.confirmed {
            goal.validate()?;
        }
        Ok(())
    }
}

/// One step of teaching, as the dashboard or the robot's own interface
/// sends it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum TeachStep {
    /// An object was placed (a demonstration).
    Demonstrate(Placement),
    /// Take back the last demonstration.
    Undo,
    Specify {
        parameter: Parameter,
        value: Value,
    },
    Unspecify(Parameter),
    /// Pick suggestion `index` (0-based) of the current top four.
    Select(u8),
    /// End teaching with the most likely arrangement as the goal.
    Confirm,
}

impl Validate for TeachStep {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            TeachStep::Demonstrate(p) => p.validate(),
            TeachStep::Specify { parameter, value } => value.check_for(*parameter),
            TeachStep::Select(i) => in_range("select.index", (*i).into(), 0.0, (SUGGESTIONS - 1) as f64),
            TeachStep::Undo | TeachStep::Unspecify(_) | TeachStep::Confirm => Ok(()),
        }
    }
}
