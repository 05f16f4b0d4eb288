//! The shelf arrangement τ of the paper (Sec. III-B) and its geometry.
//!
//! τ = (rows n, columns m, stacks s, row gap dⁿ, column gap dᵐ). The paper's
//! gaps are binary (touching or not); here they are distances in metres, so
//! the binary value is `gap.is_touching()`, and a negative gap means items
//! overlap, which is how interleaved soft packs are expressed (the paper's
//! Sec. III-F: "interleaved arrangements by changing dᵐ, dⁿ"). Off-grid rows
//! (Fig. 3b) and label orientation are the other extensions the paper names.
//!
//! Shelf frame, used by every crate: origin at the front-left corner of the
//! shelf location's board surface, x to the right along the board (columns),
//! y into the shelf (rows, front to back), z up. θ turns about z; θ = 0 has
//! the product's front facing the aisle.

use serde::{Deserialize, Serialize};
use std::fmt;
use thiserror::Error;

use crate::product::Product;
use crate::validate::{in_range, Validate, ValidationError};

/// Most columns in an arrangement (the paper's bound, from Table I).
pub const MAX_COLUMNS: u8 = 7;
/// Most stacks in an arrangement (the paper's bound, from Table I).
pub const MAX_STACKS: u8 = 5;
/// Most rows when given as an exact count. The paper's inference only tells
/// one row from "fill the depth"; exact counts come from Table II's tasks.
pub const MAX_ROW_COUNT: u8 = 12;
/// Largest gap between neighbours, in metres.
pub const MAX_GAP_M: f32 = 0.30;
/// Deepest overlap of interleaved items, in metres (negative gap).
pub const MAX_OVERLAP_M: f32 = 0.15;
/// Gaps at or below this are "touching" (the paper's d = 0): 5 mm absorbs
/// perception noise and label wrap.
pub const TOUCHING_TOLERANCE_M: f32 = 0.005;

/// Rows front to back: an exact count, or as many as the shelf depth holds
/// (the paper's n = 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Rows {
    Count(u8),
    FillDepth,
}

/// Distance between neighbouring items in metres; negative is overlap.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(transparent)]
pub struct Gap(pub f32);

impl Gap {
    pub const TOUCHING: Gap = Gap(0.0);

    /// The paper's binary dⁿ/dᵐ: true for "touching".
    pub fn is_touching(self) -> bool {
        self.0.abs() <= TOUCHING_TOLERANCE_M
    }

    pub fn metres(self) -> f64 {
        f64::from(self.0)
    }
}

/// How consecutive rows sit relative to each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Layout {
    /// Rows aligned behind each other (Fig. 3a).
    #[default]
    Grid,
    /// Every other row shifted by half a column pitch, rows nested into the
    /// hollows of the previous one (cylinders, Fig. 3b).
    OffGrid,
    /// Soft packs overlapping their neighbours (Fig. 3c); needs a negative gap.
    Interleaved,
}

/// Which way the product's label must face.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum LabelOrientation {
    /// Any orientation is fine (e.g. cylinders with a wrap-around label).
    #[default]
    Any,
    /// Label towards the aisle (θ = 0), the usual facing rule.
    Front,
}

/// A goal shelf arrangement τ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Arrangement {
    pub rows: Rows,
    pub columns: u8,
    pub stacks: u8,
    pub row_gap: Gap,
    pub column_gap: Gap,
    pub layout: Layout,
    pub label: LabelOrientation,
}

impl Default for Arrangement {
    /// The single most common arrangement of Table I: one column, one stack,
    /// rows filling the depth, touching.
    fn default() -> Self {
        Arrangement {
            rows: Rows::FillDepth,
            columns: 1,
            stacks: 1,
            row_gap: Gap::TOUCHING,
            column_gap: Gap::TOUCHING,
            layout: Layout::Grid,
            label: LabelOrientation::Any,
        }
    }
}

impl Validate for Arrangement {
    fn validate(&self) -> Result<(), ValidationError> {
        if let Rows::Count(n) = self.rows {
            in_range("arrangement.rows", n.into(), 1.0, MAX_ROW_COUNT.into())?;
        }
        in_range("arrangement.columns", self.columns.into(), 1.0, MAX_COLUMNS.into())?;
        in_range("arrangement.stacks", self.stacks.into(), 1.0, MAX_STACKS.into())?;
        let min_gap = if self.layout == Layout::Interleaved { -MAX_OVERLAP_M } else { 0.0 };
        in_range("arrangement.row_gap", self.row_gap.metres(), min_gap.into(), MAX_GAP_M.into())?;
        in_range("arrangement.column_gap", self.column_gap.metres(), min_gap.into(), MAX_GAP_M.into())?;
        if self.layout == Layout::Interleaved && self.row_gap.0 >= 0.0 && self.column_gap.0 >= 0.0 {
            return Err(ValidationError::Invalid {
                field: "arrangement.layout",
                reason: "interleaved needs a negative (overlapping) row or column gap".into(),
            });
        }
        Ok(())
    }
}

impl fmt::Display for Arrangement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.rows {
            Rows::Count(n) => write!(f, "{n} row{}", plural(n))?,
            Rows::FillDepth => write!(f, "rows filling the depth")?,
        }
        write!(f, " × {} column{} × {} stack{}", self.columns, plural(self.columns), self.stacks, plural(self.stacks))?;
        let gap = |g: Gap| if g.is_touching() { "touching".to_string() } else { format!("{:.0} mm", g.0 * 1000.0) };
        write!(f, ", rows {}, columns {}", gap(self.row_gap), gap(self.column_gap))?;
        match self.layout {
            Layout::Grid => Ok(()),
            Layout::OffGrid => write!(f, ", off-grid"),
            Layout::Interleaved => write!(f, ", interleaved"),
        }
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Layout::Grid => "grid",
            Layout::OffGrid => "off-grid",
            Layout::Interleaved => "interleaved",
        })
    }
}

fn plural(n: u8) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

/// The free space of one shelf location: board width and depth, and the
/// clearance to the board above.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfGeometry {
    pub width_m: f64,
    pub depth_m: f64,
    pub clearance_m: f64,
}

impl Default for ShelfGeometry {
    /// A common gondola board section: 1 m wide, 40 cm deep, 35 cm clear.
    fn default() -> Self {
        ShelfGeometry { width_m: 1.0, depth_m: 0.40, clearance_m: 0.35 }
    }
}

impl Validate for ShelfGeometry {
    fn validate(&self) -> Result<(), ValidationError> {
        in_range("shelf.width_m", self.width_m, 0.05, 5.0)?;
        in_range("shelf.depth_m", self.depth_m, 0.05, 2.0)?;
        in_range("shelf.clearance_m", self.clearance_m, 0.02, 3.0)
    }
}

/// One goal position: grid indices and the pose of the item's bottom centre
/// in the shelf frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Slot {
    pub row: u8,
    pub column: u8,
    pub stack: u8,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub theta: f64,
}

/// Why an arrangement cannot be laid out on a shelf.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LayoutError {
    #[error("{columns} columns need {needed_m:.3} m of width, the shelf has {available_m:.3} m")]
    TooWide { columns: u8, needed_m: f64, available_m: f64 },
    #[error("{rows} rows need {needed_m:.3} m of depth, the shelf has {available_m:.3} m")]
    TooDeep { rows: u8, needed_m: f64, available_m: f64 },
    #[error("{stacks} stacks need {needed_m:.3} m of height, the shelf has {available_m:.3} m clear")]
    TooHigh { stacks: u8, needed_m: f64, available_m: f64 },
    #[error("invalid input: {0}")]
    Invalid(#[from] ValidationError),
}

impl Arrangement {
    /// Distance between column centres.
    pub fn column_pitch(&self, product: &Product) -> f64 {
        product.width_m + self.column_gap.metres()
    }

    /// Distance between row centres, front to back. Off-grid rows nest into
    /// the previous row's hollows: for touching cylinders that is d·√3/2.
    pub fn row_pitch(&self, product: &Product) -> f64 {
        let straight = product.depth_m + self.row_gap.metres();
        match self.layout {
            Layout::OffGrid => {
                let half = self.column_pitch(product) / 2.0;
                let nested = (straight * straight - half * half).max(0.0).sqrt();
                if nested > 0.0 {
                    nested
                } else {
                    straight
                }
            }
            Layout::Grid | Layout::Interleaved => straight,
        }
    }

    /// The number of rows this arrangement has on `shelf`.
    pub fn row_count(&self, product: &Product, shelf: &ShelfGeometry) -> u8 {
        match self.rows {
            Rows::Count(n) => n,
            Rows::FillDepth => {
                let pitch = self.row_pitch(product);
                if shelf.depth_m < product.depth_m || pitch <= 0.0 {
                    return 0;
                }
                // Small epsilon: a shelf exactly k items deep holds k rows.
                let extra = ((shelf.depth_m - product.depth_m) / pitch + 1e-9).floor();
                (1.0 + extra).min(f64::from(u8::MAX)) as u8
            }
        }
    }

    /// Every goal slot on `shelf`, in the order a robot fills them: back row
    /// first (so it never reaches over placed items), left to right, bottom
    /// to top.
    pub fn slots(&self, product: &Product, shelf: &ShelfGeometry) -> Result<Vec<Slot>, LayoutError> {
        self.validate()?;
        product.validate()?;
        shelf.validate()?;
        let rows = self.row_count(product, shelf);
        let column_pitch = self.column_pitch(product);
        let row_pitch = self.row_pitch(product);
        let staggered = matches!(self.layout, Layout::OffGrid | Layout::Interleaved) && rows > 1;
        let stagger = if staggered { column_pitch / 2.0 } else { 0.0 };
        let width_needed = product.width_m + column_pitch * f64::from(self.columns - 1) + stagger;
        if width_needed > shelf.width_m + 1e-9 {
            return Err(LayoutError::TooWide { columns: self.columns, needed_m: width_needed, available_m: shelf.width_m });
        }
        let depth_needed = product.depth_m + row_pitch * f64::from(rows.max(1) - 1);
        if rows == 0 || depth_needed > shelf.depth_m + 1e-9 {
            return Err(LayoutError::TooDeep { rows: rows.max(1), needed_m: depth_needed, available_m: shelf.depth_m });
        }
        let height_needed = product.height_m * f64::from(self.stacks);
        if height_needed > shelf.clearance_m + 1e-9 {
            return Err(LayoutError::TooHigh { stacks: self.stacks, needed_m: height_needed, available_m: shelf.clearance_m });
        }
        let mut slots = Vec::with_capacity(usize::from(rows) * usize::from(self.columns) * usize::from(self.stacks));
        for row in (0..rows).rev() {
            let shift = if staggered && row % 2 == 1 { stagger } else { 0.0 };
            for column in 0..self.columns {
                for stack in 0..self.stacks {
                    slots.push(Slot {
                        row,
                        column,
                        stack,
                        x: product.width_m / 2.0 + column_pitch * f64::from(column) + shift,
                        y: product.depth_m / 2.0 + row_pitch * f64::from(row),
                        z: product.height_m * f64::from(stack),
                        theta: 0.0,
                    });
                }
            }
        }
        Ok(slots)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::product::Shape;

    fn can() -> Product {
        Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap()
    }

    #[test]
    fn fill_depth_counts_rows_that_fit() {
        let a = Arrangement { columns: 2, ..Arrangement::default() };
        let shelf = ShelfGeometry { width_m: 0.5, depth_m: 0.30, clearance_m: 0.3 };
        // 0.30 / 0.075 = 4 touching rows exactly.
        assert_eq!(a.row_count(&can(), &shelf), 4);
        assert_eq!(a.slots(&can(), &shelf).unwrap().len(), 8);
    }

    #[test]
    fn off_grid_rows_nest() {
        let a = Arrangement { rows: Rows::Count(3), columns: 3, layout: Layout::OffGrid, ..Arrangement::default() };
        let pitch = a.row_pitch(&can());
        assert!((pitch - 0.075 * 3f64.sqrt() / 2.0).abs() < 1e-9);
        let slots = a.slots(&can(), &ShelfGeometry::default()).unwrap();
        let odd = slots.iter().find(|s| s.row == 1 && s.column == 0).unwrap();
        assert!((odd.x - (0.0375 + 0.0375)).abs() < 1e-9);
    }

    #[test]
    fn arrangement_too_wide_is_an_error() {
        let a = Arrangement { rows: Rows::Count(1), columns: 7, column_gap: Gap(0.3), ..Arrangement::default() };
        assert!(matches!(a.slots(&can(), &ShelfGeometry::default()), Err(LayoutError::TooWide { .. })));
    }

    #[test]
    fn validate_rejects_out_of_bounds() {
        let base = Arrangement::default();
        assert!(Arrangement { columns: 0, ..base }.validate().is_err());
        assert!(Arrangement { columns: 8, ..base }.validate().is_err());
        assert!(Arrangement { stacks: 6, ..base }.validate().is_err());
        assert!(Arrangement { rows: Rows::Count(0), ..base }.validate().is_err());
        assert!(Arrangement { row_gap: Gap(f32::NAN), ..base }.validate().is_err());
        assert!(Arrangement { column_gap: Gap(-0.01), ..base }.validate().is_err());
        assert!(Arrangement { layout: Layout::Interleaved, ..base }.validate().is_err());
        assert!(Arrangement { layout: Layout::Interleaved, column_gap: Gap(-0.02), ..base }.validate().is_ok());
    }
}
