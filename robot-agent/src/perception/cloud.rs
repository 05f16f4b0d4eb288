//! Point clouds as the camera gives them: organized (one point per pixel,
//! NaN where the sensor returned nothing), in metres.

use nalgebra::{Isometry3, Point3};

/// An organized cloud: `width × height` points, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct OrganizedCloud {
    pub width: usize,
    pub height: usize,
    pub points: Vec<[f32; 3]>,
}

impl OrganizedCloud {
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
        OrganizedCloud { width: self.width, height: self.height, points }
    }
}
