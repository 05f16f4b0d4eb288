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

impl std::fmt::Display for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
            Shape::SquarePyramid => "square pyramid",
            Shape::Cone => "cone",
            Shape::SoftPack => "soft pack",
        })
    }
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

/// The products of the paper's benchmark tasks (Table II) with typical
/// retail dimensions: what a new store starts its catalogue with.
pub fn table_ii_products() -> Vec<Product> {
    let p = |name: &str, shape, w, d, h| Product { name: name.to_string(), shape, width_m: w, depth_m: d, height_m: h };
    vec![
        p("tin can", Shape::Cylinder, 0.075, 0.075, 0.11),
        p("soda can", Shape::Cylinder, 0.066, 0.066, 0.122),
        p("cereal box", Shape::Box, 0.19, 0.07, 0.28),
        p("toothpaste", Shape::Box, 0.045, 0.19, 0.04),
        p("candy bag", Shape::SoftPack, 0.12, 0.04, 0.18),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_ii_products_are_valid() {
        for product in table_ii_products() {
            product.validate().unwrap_or_else(|e| panic!("{}: {e}", product.name));
        }
    }
}
