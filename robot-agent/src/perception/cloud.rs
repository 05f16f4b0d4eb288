//! Point clouds as the camera gives them: organized (one point per pixel,
//! NaN where the sensor returned nothing), in metres, with the colour of
//! each pixel when the sensor gives one (an RGB-D camera's registered
//! colour: PCD's and PointCloud2's `rgb`/`rgba` fields).

use nalgebra::{Isometry3, Point3};

/// An organized cloud: `width × height` points, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct OrganizedCloud {
    pub width: usize,
    pub height: usize,
    pub points: Vec<[f32; 3]>,
    /// Red, green, blue per point, in the points' order; empty when the
    /// cloud has no colour.
    pub colours: Vec<[u8; 3]>,
}

impl OrganizedCloud {
    /// A cloud without colour.
    pub fn new(width: usize, height: usize, points: Vec<[f32; 3]>) -> Self {
        OrganizedCloud { width, height, points, colours: Vec::new() }
    }

    /// The colour of point `i`, when the cloud has colour.
    pub fn colour(&self, i: usize) -> Option<[u8; 3]> {
        self.colours.get(i).copied()
    }

    /// Points that are valid (finite).
    pub fn valid(&self) -> impl Iterator<Item = &[f32; 3]> {
        self.points.iter().filter(|p| p[0].is_finite() && p[1].is_finite() && p[2].is_finite())
    }

    pub fn valid_count(&self) -> usize {
        self.valid().count()
    }

    /// The same cloud with every point moved by `pose` (e.g. from the
    /// camera's optical frame into `base_link`).
    pub fn transformed(&self, pose: &Isometry3<f64>) -> OrganizedCloud {
        let pose = pose.cast::<f32>();
        let points = self
            .points
            .iter()
            .map(|p| {
                if p[0].is_finite() && p[1].is_finite() && p[2].is_finite() {
                    let q = pose * Point3::new(p[0], p[1], p[2]);
                    [q.x, q.y, q.z]
                } else {
                    *p
                }
            })
            .collect();
        OrganizedCloud { width: self.width, height: self.height, points, colours: self.colours.clone() }
    }
}
