//! Perception (paper Sec. III-F): from one depth frame to the shelf
//! surfaces and the objects on them, in the shelf frame that goal inference
//! and action execution use.
//!
//! The pipeline, all in one pass or a few over the frame's points, at full
//! resolution (no voxel grid):
//! 1. Into the working frame: `base_link` when the camera pose is known;
//!    otherwise the frame of the dominant support plane (RANSAC), x along
//!    the camera's horizontal view, z up.
//! 2. Crop to the workspace.
//! 3. Horizontal surfaces: peaks of a 2 mm height histogram. A peak is an
//!    object-top plane, not a board, when the objects' front faces are seen
//!    just below its front outline; several boards are found at once.
//! 4. Per board: a 5 mm height map of the points above it, each cell
//!    quantized to a stack level by the product height (known, or measured
//!    from the first object, as the paper does).
//! 5. Objects: connected cells of one level; merged clusters of touching
//!    objects (the paper's limitation 2) are split with the product's
//!    footprint: erosion for round products, a footprint lattice for boxes,
//!    then a Lloyd refinement of the centres.
//! 6. A stack of level L yields L objects, levels 0 to L − 1.

pub mod cloud;
mod discs;
mod height_map;
mod lattice;
pub mod pcd;
mod plane;
mod surfaces;

use nalgebra::{Isometry3, Point3};
use protocol::Product;
use serde::Serialize;
use thiserror::Error;

pub use cloud::OrganizedCloud;

/// Why a frame could not be perceived.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PerceptionError {
    #[error("the cloud has no points")]
    EmptyCloud,
    #[error("the cloud has no valid (finite) point")]
    NoValidPoints,
    #[error("no horizontal support surface in view ({points} points in the workspace)")]
    NoSurface { points: usize },
    #[error("{name} ({width:.3} × {depth:.3} m) is larger than the shelf surface in view ({surface_width:.3} × {surface_depth:.3} m)")]
    ProductTooLarge { name: String, width: f64, depth: f64, surface_width: f64, surface_depth: f64 },
    #[error("invalid product: {0}")]
    BadProduct(String),
}

/// Tunables, with the values the benchmark was measured with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerceptionConfig {
    /// Workspace in `base_link` (metres), min and max corners, when the
    /// camera pose is known.
    pub crop_min: [f32; 3],
    pub crop_max: [f32; 3],
    /// Workspace in the support plane's frame (z up from the plane) when it
    /// is not: the plane itself must stay in.
    pub plane_crop_min: [f32; 3],
    pub plane_crop_max: [f32; 3],
    /// Height histogram bin.
    pub bin_m: f32,
    /// Points a horizontal surface needs.
    pub min_surface_points: usize,
    /// Half thickness of a surface's band of points.
    pub band_m: f32,
    /// Points below this height above a surface belong to it, not to objects.
    pub min_object_height_m: f32,
    /// Height-map cell.
    pub cell_m: f64,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig {
            crop_min: [0.1, -1.5, 0.05],
            crop_max: [2.0, 1.5, 2.2],
            plane_crop_min: [-3.0, -3.0, -0.03],
            plane_crop_max: [3.0, 3.0, 1.5],
            bin_m: 0.002,
            min_surface_points: 400,
            band_m: 0.006,
            min_object_height_m: 0.012,
            cell_m: 0.005,
        }
    }
}

/// A horizontal support surface (a board).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Surface {
    /// Height in the working frame.
    pub height_m: f64,
    /// The board's shelf frame in the working frame: origin at the front
    /// edge and the left end of the part in view, x to the right, y in.
    #[serde(skip)]
    pub frame: Isometry3<f64>,
    /// Extent in view along the board and into the shelf.
    pub width_m: f64,
    pub depth_m: f64,
    pub points: usize,
}

/// One perceived object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacedObject {
    /// Index into [`Perception::surfaces`].
    pub surface: usize,
    /// Bottom centre in the surface's shelf frame, yaw, stack level.
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub stack: u8,
    /// Width and depth of its footprint.
    pub footprint: [f64; 2],
    /// Its centre (bottom) in the working frame.
    pub position: [f64; 3],
}

/// What one frame shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Perception {
    pub surfaces: Vec<Surface>,
    pub objects: Vec<PlacedObject>,
    /// The product height stacks were counted with.
    pub product_height_m: f64,
    /// The working frame in the cloud's frame.
    #[serde(skip)]
    pub working_frame: Isometry3<f64>,
    pub points_in_workspace: usize,
}

/// Perceives one frame. `camera_in_base`: the camera's pose (then the
/// working frame is `base_link`); without it the dominant support plane is
/// found and used. `product`: what stands on the shelf (its footprint splits
/// touching objects and its height counts stacks); without it the first
/// object found sets the height and footprint.
pub fn perceive(
    cloud: &OrganizedCloud,
    camera_in_base: Option<&Isometry3<f64>>,
    product: Option<&Product>,
    config: &PerceptionConfig,
) -> Result<Perception, PerceptionError> {
    if cloud.points.is_empty() {
        return Err(PerceptionError::EmptyCloud);
    }
    if let Some(p) = product {
        protocol::Validate::validate(p).map_err(|e| PerceptionError::BadProduct(e.to_string()))?;
    }
    // 1. The working frame.
    let working_frame = match camera_in_base {
        Some(pose) => *pose,
        None => plane::dominant_plane_frame(cloud)?,
    };
    let t = working_frame.cast::<f32>();
    // 2. Crop, transforming as we go.
    let (lo, hi) = if camera_in_base.is_some() { (config.crop_min, config.crop_max) } else { (config.plane_crop_min, config.plane_crop_max) };
    let mut points: Vec<[f32; 3]> = Vec::with_capacity(cloud.points.len() / 2);
    for p in &cloud.points {
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
            continue;
        }
        let q = t * Point3::new(p[0], p[1], p[2]);
        if q.x >= lo[0] && q.x <= hi[0] && q.y >= lo[1] && q.y <= hi[1] && q.z >= lo[2] && q.z <= hi[2] {
            points.push([q.x, q.y, q.z]);
        }
    }
    if points.is_empty() && cloud.valid_count() == 0 {
        return Err(PerceptionError::NoValidPoints);
    }
    // 3. Surfaces.
    let surfaces = surfaces::find_surfaces(&points, config);
    if surfaces.is_empty() {
        return Err(PerceptionError::NoSurface { points: points.len() });
    }
    if let Some(p) = product {
        let widest = surfaces.iter().map(|s| (s.width_m, s.depth_m)).fold((0.0f64, 0.0f64), |a, b| (a.0.max(b.0), a.1.max(b.1)));
        if p.width_m.min(p.depth_m) > widest.0.max(widest.1) || (p.width_m > widest.0 && p.depth_m > widest.0) {
            return Err(PerceptionError::ProductTooLarge {
                name: p.name.clone(),
                width: p.width_m,
                depth: p.depth_m,
                surface_width: widest.0,
                surface_depth: widest.1,
            });
        }
    }
    // 4–6. Objects per surface.
    let mut objects = Vec::new();
    let mut product_height = product.map(|p| p.height_m);
    for (index, surface) in surfaces.iter().enumerate() {
        let upper = surfaces.iter().map(|s| s.height_m).filter(|&h| h > surface.height_m + 0.05).fold(f64::INFINITY, f64::min);
        objects.extend(height_map::objects_on(&points, index, surface, upper, product, &mut product_height, config));
    }
    Ok(Perception { surfaces, objects, product_height_m: product_height.unwrap_or(0.0), working_frame, points_in_workspace: points.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_clouds_are_typed_errors() {
        let config = PerceptionConfig::default();
        let empty = OrganizedCloud { width: 0, height: 0, points: Vec::new() };
        assert_eq!(perceive(&empty, None, None, &config).unwrap_err(), PerceptionError::EmptyCloud);
        let nan = OrganizedCloud { width: 4, height: 1, points: vec![[f32::NAN; 3]; 4] };
        assert_eq!(perceive(&nan, Some(&Isometry3::identity()), None, &config).unwrap_err(), PerceptionError::NoValidPoints);
        assert_eq!(perceive(&nan, None, None, &config).unwrap_err(), PerceptionError::NoValidPoints);
        // A vertical wall only: no horizontal surface.
        let wall: Vec<[f32; 3]> = (0..2000).map(|i| [1.0, (i % 40) as f32 * 0.01, 0.5 + (i / 40) as f32 * 0.01]).collect();
        let wall = OrganizedCloud { width: 2000, height: 1, points: wall };
        assert!(matches!(perceive(&wall, Some(&Isometry3::identity()), None, &config), Err(PerceptionError::NoSurface { .. })));
    }
}
