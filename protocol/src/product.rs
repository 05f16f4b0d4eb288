//! Products: the footprint shape categories of the paper's Fig. 2 and their
//! real dimensions.

use serde::{Deserialize, Serialize};

use crate::validate::{in_range, text, Validate, ValidationError};

/// Longest product name.
pub const MAX_NAME_LEN: usize = 80;
/// Largest product dimension the Fetch gripper (10 cm opening) and shelf
/// handling make sense for; anything bigger is a data error.
pub const MAX_DIMENSION_M: f64 = 1.0;
/// Smallest product dimension.
pub const MIN_DIMENSION_M: f64 = 0.005;

/// The shape categories that cover 98.7% of the Freiburg data set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Shape {
    /// Rectangular prism: stackable, grid.
    Box,
    /// Circular base, flat top: stackable, grid or off-grid.
    Cylinder,
    /// Rectangular base, irregular top: not stackable.
    SquarePyramid,
    /// Circular base, irregular top (bottles): not stackable.
    Cone,
    /// Bags: no fixed shape, may interleave.
    SoftPack,
}

impl Shape {
    /// Whether the top is flat enough to stack on (Fig. 2).
    pub fn stackable(self) -> bool {
        matches!(self, Shape::Box | Shape::Cylinder)
    }

    /// Whether the base is circular (width is the diameter).
    pub fn round(self) -> bool {
        matches!(self, Shape::Cylinder | Shape::Cone)
    }
}

/// A product with its footprint: width along the board (x), depth into the
/// shelf (y), height (z), all in metres, as it stands with its label front.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Product {
    pub name: String,
    pub shape: Shape,
    pub width_m: f64,
    pub depth_m: f64,
    pub height_m: f64,
}

impl Product {
    /// Builds a validated product.
    pub fn new(name: impl Into<String>, shape: Shape, width_m: f64, depth_m: f64, height_m: f64) -> Result<Self, ValidationError> {
        let product = Product { name: name.into(), shape, width_m, depth_m, height_m };
        product.validate()?;
        Ok(product)
    }
}

impl Validate for Product {
    fn validate(&self) -> Result<(), ValidationError> {
        text("product.name", &self.name, MAX_NAME_LEN)?;
        in_range("product.width_m", self.width_m, MIN_DIMENSION_M, MAX_DIMENSION_M)?;
        in_range("product.depth_m", self.depth_m, MIN_DIMENSION_M, MAX_DIMENSION_M)?;
        in_range("product.height_m", self.height_m, MIN_DIMENSION_M, MAX_DIMENSION_M)?;
        if self.shape.round() && (self.width_m - self.depth_m).abs() > 1e-6 {
            return Err(ValidationError::Invalid {
                field: "product.shape",
                reason: format!("a round base needs width = depth (diameter), got {} and {}", self.width_m, self.depth_m),
            });
        }
        Ok(())
    }
}
