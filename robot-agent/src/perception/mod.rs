//! Perception (paper Sec. III-F): from one depth frame to the shelf
//! surfaces and the objects on them, in the shelf frame that goal inference
//! and action execution use.
//!
//! The pipeline, all in one pass or a few over the frame's points, at full
//! resolution (no voxel grid):
//! 1. Into the working frame: `base_link` when the camera pose is known;
//!    otherwise the frame of the dominant support plane (RANSAC), x along
//!    the camera's horizontal view, z up.
//! 2. Crop to the workspace and the sensor's reliable range; what is cut
//!    is background, counted.
//! 3. Horizontal surfaces: peaks of a 2 mm height histogram. A peak is an
//!    object-top plane, not a board, when the objects' front faces are seen
//!    just below its front outline; several boards are found at once.
//! 4. Per board: a 5 mm height map of the points above it (`height_map`),
//!    and its connected segments (`segments`): one per object standing on
//!    the board, whatever it is, with its oriented box. A part that floats
//!    beside a larger segment (a handle, seen apart or joined) belongs to
//!    it (`appendages`) and is left out of fitting the product.
//! 5. With a known product (`objects`): cells quantized to stack levels by
//!    its height; merged clusters of touching products (the paper's
//!    limitation 2) split with its footprint (discs for round products, a
//!    footprint lattice for boxes). A segment becomes products only when a
//!    whole number of them explains it; otherwise it is an unknown object.
//! 6. A stack of level L yields L objects, levels 0 to L − 1.
//! 7. With colour and a product whose look has a label face (`looks`):
//!    which way each one's label faces (`labels`).

mod appendages;
pub mod cloud;
mod discs;
mod height_map;
mod labels;
mod lattice;
pub mod looks;
mod objects;
pub mod pcd;
mod plane;
mod segments;
mod surfaces;

use nalgebra::{Isometry3, Point3};
use protocol::Product;
use serde::Serialize;
use thiserror::Error;

pub use cloud::OrganizedCloud;
pub use labels::{normalise as normalise_angle, LabelEvidence, LabelReading};

/// Why a frame could not be perceived.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PerceptionError {
    #[error("the cloud has no points")]
    EmptyCloud,
    #[error("the cloud has no valid (finite) point")]
    NoValidPoints,
    #[error("the cloud looks like millimetres, not metres: its median depth is {median:.0} (pass a cloud in metres)")]
    Millimetres { median: f64 },
    #[error("no support surface in view ({points} points in the workspace)")]
    NoSurface { points: usize },
    #[error("{name} ({width:.3} × {depth:.3} m) is larger than the shelf surface in view ({surface_width:.3} × {surface_depth:.3} m)")]
    ProductTooLarge { name: String, width: f64, depth: f64, surface_width: f64, surface_depth: f64 },
    #[error("invalid product: {0}")]
    BadProduct(String),
}

/// What frame the cloud's points are in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CloudFrame<'a> {
    /// The camera's optical frame, with the camera's pose in `base_link`:
    /// the working frame is `base_link`.
    Camera(&'a Isometry3<f64>),
    /// The camera's optical frame without a pose: the support plane sets
    /// the working frame.
    CameraUnposed,
    /// Already in `base_link` (a recorded, transformed cloud): no sensor
    /// range applies and objects carry no camera position.
    Base,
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
    /// The sensor's reliable depth (camera z): farther points are
    /// background. 1.4 m for the Fetch's Primesense Carmine 1.09.
    pub max_range_m: f32,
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
    /// Points an object needs.
    pub min_object_points: usize,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig {
            crop_min: [0.1, -1.5, 0.05],
            crop_max: [2.0, 1.5, 2.2],
            plane_crop_min: [-3.0, -3.0, -0.03],
            plane_crop_max: [3.0, 3.0, 1.5],
            max_range_m: 1.4,
            bin_m: 0.002,
            min_surface_points: 400,
            band_m: 0.006,
            min_object_height_m: 0.012,
            cell_m: 0.005,
            min_object_points: 60,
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

/// Which mode produced an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectKind {
    /// One of the known product, its extents explained by a whole number
    /// of it.
    Product,
    /// One connected segment standing on the surface, as a box.
    Unknown,
}

/// One perceived object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacedObject {
    pub kind: ObjectKind,
    /// Index into [`Perception::surfaces`].
    pub surface: usize,
    /// Bottom centre in the surface's shelf frame, yaw, stack level.
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub stack: u8,
    /// Width (along the yawed x) and depth of its footprint, and height.
    pub footprint: [f64; 2],
    pub height_m: f64,
    /// Its centre (bottom) in the working frame.
    pub position: [f64; 3],
    /// The centre of its box in the camera's optical frame, when the cloud
    /// is in the camera frame (to point the head or the arm at it).
    pub camera_xyz: Option<[f64; 3]>,
    /// Points of the segment it came from.
    pub points: usize,
    /// It touches the image border, the sensor's range or the workspace:
    /// part of it may be out of view.
    pub truncated: bool,
    /// Which way its label faces, when the cloud has colour, the product
    /// has a label face and the faces that tell are in view.
    pub label: Option<LabelReading>,
}

/// Points that were not the surfaces or the objects on them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Background {
    /// Farther than the sensor's reliable range.
    pub beyond_range: usize,
    /// Outside the workspace or every surface's extent, or below a surface.
    pub outside_surfaces: usize,
    /// Between a foreground and a background neighbour: a structured-light
    /// sensor's mixed pixels at depth edges, floating in the air.
    pub flying_pixels: usize,
    /// In segments too small to be objects (noise).
    pub noise: usize,
}

/// What one frame shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Perception {
    pub surfaces: Vec<Surface>,
    pub objects: Vec<PlacedObject>,
    /// The product height stacks were counted with (0 without a product).
    pub product_height_m: f64,
    /// The working frame in the cloud's frame.
    #[serde(skip)]
    pub working_frame: Isometry3<f64>,
    pub points_in_workspace: usize,
    pub background: Background,
}

impl Perception {
    /// The objects of the known product.
    pub fn products(&self) -> impl Iterator<Item = &PlacedObject> {
        self.objects.iter().filter(|o| o.kind == ObjectKind::Product)
    }

    /// The objects that are not the product.
    pub fn unknown(&self) -> impl Iterator<Item = &PlacedObject> {
        self.objects.iter().filter(|o| o.kind == ObjectKind::Unknown)
    }
}

/// A point in the working frame with what the crop knew of it: whether it
/// lies at the edge of the view (image border, range limit), its colour.
#[derive(Debug, Clone, Copy)]
pub(crate) struct WorkPoint {
    pub p: [f32; 3],
    pub at_edge: bool,
    /// Its colour, when the cloud has colour.
    pub coloured: bool,
    pub rgb: [u8; 3],
}

/// Perceives one frame. `frame`: what the points are in (and so the
/// working frame). `product`: what stands on the shelf; its footprint splits
/// touching objects and its height counts stacks, and a segment no whole
/// number of it explains is an unknown object. Without it, every segment is
/// an unknown object.
pub fn perceive(cloud: &OrganizedCloud, frame: CloudFrame<'_>, product: Option<&Product>, config: &PerceptionConfig) -> Result<Perception, PerceptionError> {
    if cloud.points.is_empty() {
        return Err(PerceptionError::EmptyCloud);
    }
    if let Some(p) = product {
        protocol::Validate::validate(p).map_err(|e| PerceptionError::BadProduct(e.to_string()))?;
    }
    check_units(cloud)?;
    // 1. The working frame.
    let in_camera = !matches!(frame, CloudFrame::Base);
    let max_range = if in_camera { config.max_range_m } else { f32::INFINITY };
    let working_frame = match frame {
        CloudFrame::Camera(pose) => *pose,
        CloudFrame::Base => Isometry3::identity(),
        CloudFrame::CameraUnposed => plane::dominant_plane_frame(cloud, max_range)?,
    };
    let t = working_frame.cast::<f32>();
    // 2. Crop, transforming as we go.
    let (lo, hi) = if matches!(frame, CloudFrame::CameraUnposed) { (config.plane_crop_min, config.plane_crop_max) } else { (config.crop_min, config.crop_max) };
    let view_edge = ViewEdge::of(cloud);
    let mut background = Background::default();
    let mut points: Vec<WorkPoint> = Vec::with_capacity(cloud.points.len() / 2);
    for (i, p) in cloud.points.iter().enumerate() {
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
            continue;
        }
        if p[2] > max_range {
            background.beyond_range += 1;
            continue;
        }
        let q = t * Point3::new(p[0], p[1], p[2]);
        if q.x >= lo[0] && q.x <= hi[0] && q.y >= lo[1] && q.y <= hi[1] && q.z >= lo[2] && q.z <= hi[2] {
            if in_camera && view_edge.flying(cloud, i) {
                background.flying_pixels += 1;
                continue;
            }
            let colour = cloud.colour(i);
            points.push(WorkPoint {
                p: [q.x, q.y, q.z],
                at_edge: view_edge.at(i) || p[2] > max_range - 0.02,
                coloured: colour.is_some(),
                rgb: colour.unwrap_or_default(),
            });
        } else {
            background.outside_surfaces += 1;
        }
    }
    if points.is_empty() && cloud.valid_count() == 0 {
        return Err(PerceptionError::NoValidPoints);
    }
    // 3. Surfaces.
    let (surfaces, by_height) = surfaces::find_surfaces(points, config);
    let points = &by_height.points;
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
    let mut claimed = vec![false; points.len()];
    for (index, surface) in surfaces.iter().enumerate() {
        let upper = surfaces.iter().map(|s| s.height_m).filter(|&h| h > surface.height_m + 0.05).fold(f64::INFINITY, f64::min);
        // Only the points in the map's heights: a slice of them.
        let (lo, hi) = height_map::heights_of(surface, upper);
        let range = by_height.range(lo, hi);
        let found = objects::objects_on(&points[range.clone()], &mut claimed[range], index, surface, upper, product, config);
        background.noise += found.noise_points;
        objects.extend(found.objects);
    }
    background.outside_surfaces += claimed.iter().filter(|c| !**c).count();
    if in_camera {
        let camera = working_frame.inverse();
        for o in &mut objects {
            let c = camera * Point3::new(o.position[0], o.position[1], o.position[2] + o.height_m / 2.0);
            o.camera_xyz = Some([c.x, c.y, c.z]);
        }
    }
    Ok(Perception { surfaces, objects, product_height_m: product.map_or(0.0, |p| p.height_m), working_frame, points_in_workspace: points.len(), background })
}

/// The edge of the sensor's view: the image border, moved in past the
/// columns and rows at the border that hold no return at all (a Kinect
/// leaves a band at its right border without depth), and, on each row and
/// column, its first and last return when they lie near that border (an
/// object cut by the border ends there). A pixel without a return inside
/// the view (out of range, absorbed) is no edge.
struct ViewEdge {
    width: usize,
    height: usize,
    /// The first and last columns and rows with returns.
    columns: (usize, usize),
    rows: (usize, usize),
    /// Per row and per column, the first and last return.
    row_ends: Vec<(usize, usize)>,
    column_ends: Vec<(usize, usize)>,
}

impl ViewEdge {
    /// How near the border a line's last return must be to be the edge.
    const NEAR_BORDER: usize = 16;

    fn of(cloud: &OrganizedCloud) -> Self {
        let (width, height) = (cloud.width, cloud.height);
        if height < 2 || width < 4 || width * height != cloud.points.len() {
            return ViewEdge { width: 0, height: 0, columns: (0, 0), rows: (0, 0), row_ends: Vec::new(), column_ends: Vec::new() };
        }
        // Scanning in from each border stops at the first return, so this
        // reads a few pixels a line, not the frame.
        let valid = |u: usize, v: usize| cloud.points[v * width + u][2].is_finite();
        let ends = |n: usize, at: &dyn Fn(usize) -> bool| match (0..n).find(|&i| at(i)) {
            Some(first) => (first, (0..n).rev().find(|&i| at(i)).unwrap_or(first)),
            None => (usize::MAX / 2, 0),
        };
        let row_ends: Vec<(usize, usize)> = (0..height).map(|v| ends(width, &|u| valid(u, v))).collect();
        let column_ends: Vec<(usize, usize)> = (0..width).map(|u| ends(height, &|v| valid(u, v))).collect();
        let columns = (row_ends.iter().map(|e| e.0).min().unwrap_or(0), row_ends.iter().map(|e| e.1).max().unwrap_or(width - 1));
        let rows = (column_ends.iter().map(|e| e.0).min().unwrap_or(0), column_ends.iter().map(|e| e.1).max().unwrap_or(height - 1));
        ViewEdge { width, height, columns, rows, row_ends, column_ends }
    }

    /// Pixel `i` is a veil point: it lies behind a nearer neighbour almost
    /// along the ray (within 10°), as the mixed (flying) pixels across a
    /// depth edge do, which float in the air behind an object's outline.
    /// The farther point of such a pair goes (the nearer one is the
    /// object's outline); no surface the sensor returns is seen that
    /// obliquely. The filter of ROS's `laser_filters` (ScanShadowsFilter),
    /// on the image's rows and columns.
    fn flying(&self, cloud: &OrganizedCloud, i: usize) -> bool {
        if self.width == 0 {
            return false;
        }
        const COS_10_DEG: f32 = 0.984_807_7;
        let p = cloud.points[i];
        let (u, v) = (i % self.width, i / self.width);
        let veiled_by = |j: usize| {
            let q = cloud.points[j];
            // (A neighbour without a return, NaN, is no veil either.)
            if p[2] - q[2] <= 0.015 || q[2].is_nan() {
                return false;
            }
            let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
            let along = d[0] * p[0] + d[1] * p[1] + d[2] * p[2];
            let (length2, range2) = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2], p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
            along > 0.0 && along * along > COS_10_DEG * COS_10_DEG * length2 * range2
        };
        (u > 0 && veiled_by(i - 1))
            || (u + 1 < self.width && veiled_by(i + 1))
            || (v > 0 && veiled_by(i - self.width))
            || (v + 1 < self.height && veiled_by(i + self.width))
    }

    /// Pixel `i` is within 2 pixels of the edge of the view.
    fn at(&self, i: usize) -> bool {
        if self.width == 0 {
            return false;
        }
        let (u, v) = (i % self.width, i / self.width);
        let (row, column) = (self.row_ends[v], self.column_ends[u]);
        let near = Self::NEAR_BORDER;
        (u < row.0 + 3 && row.0 < self.columns.0 + near)
            || (u + 3 > row.1 && row.1 + near > self.columns.1)
            || (v < column.0 + 3 && column.0 < self.rows.0 + near)
            || (v + 3 > column.1 && column.1 + near > self.rows.1)
    }
}

/// A cloud in millimetres has depths in the hundreds: refuse it by name
/// rather than find nothing in it.
fn check_units(cloud: &OrganizedCloud) -> Result<(), PerceptionError> {
    let mut depths: Vec<f32> = cloud.valid().step_by(97).map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).collect();
    if depths.is_empty() {
        return Ok(());
    }
    let k = depths.len() / 2;
    let (_, median, _) = depths.select_nth_unstable_by(k, f32::total_cmp);
    if *median > 30.0 {
        return Err(PerceptionError::Millimetres { median: f64::from(*median) });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_clouds_are_typed_errors() {
        let config = PerceptionConfig::default();
        let empty = OrganizedCloud::new(0, 0, Vec::new());
        assert_eq!(perceive(&empty, CloudFrame::CameraUnposed, None, &config).unwrap_err(), PerceptionError::EmptyCloud);
        let nan = OrganizedCloud::new(4, 1, vec![[f32::NAN; 3]; 4]);
        assert_eq!(perceive(&nan, CloudFrame::Base, None, &config).unwrap_err(), PerceptionError::NoValidPoints);
        assert_eq!(perceive(&nan, CloudFrame::CameraUnposed, None, &config).unwrap_err(), PerceptionError::NoValidPoints);
        // A vertical wall only: no horizontal surface.
        let wall: Vec<[f32; 3]> = (0..2000).map(|i| [1.0, (i % 40) as f32 * 0.01, 0.5 + (i / 40) as f32 * 0.01]).collect();
        let wall = OrganizedCloud::new(2000, 1, wall);
        assert!(matches!(perceive(&wall, CloudFrame::Base, None, &config), Err(PerceptionError::NoSurface { .. })));
    }
}
