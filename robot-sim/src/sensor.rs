//! What the depth sensor does to the true depth image: the clean model
//! (Gaussian axial noise and random dropouts) or a structured-light model
//! like the Fetch's Primesense Carmine and the Kinect it shares its design
//! with.
//!
//! The structured-light effects, in the order the sensor produces them:
//! - **Shadows**: the projector sits a baseline to the side of the IR
//!   camera; background the projector cannot reach past an object's edge
//!   has no pattern and so no depth (a hole beside the edge).
//! - **Edge pixels**: a pixel across a depth jump mixes foreground and
//!   background: some return a depth in between (flying pixels, floating in
//!   the air behind the edge), some none (edge dropouts).
//! - **Noise and quantization**: axial noise, then the depth recovered from
//!   a disparity measured in 1/8 pixel steps, so depth comes in steps of
//!   z² / (8 f b): about 2.9 mm at 1 m for b = 7.5 cm and f = 570 px.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Which sensor the simulated camera is, and which world it sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorModel {
    /// Gaussian noise and dropouts, on the shelf unit alone.
    Clean,
    /// Structured light, on the shelf with the store's clutter around it.
    Realistic,
}

impl SensorModel {
    pub fn noise(self) -> DepthNoise {
        match self {
            SensorModel::Clean => DepthNoise::default(),
            SensorModel::Realistic => DepthNoise::realistic(),
        }
    }

    /// Whether its scenes carry the clutter (`clutter::add_clutter`).
    pub fn cluttered(self) -> bool {
        self == SensorModel::Realistic
    }
}

impl std::str::FromStr for SensorModel {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "clean" => Ok(SensorModel::Clean),
            "realistic" => Ok(SensorModel::Realistic),
            other => Err(format!("{other:?}: clean or realistic")),
        }
    }
}

/// The structured-light sensor's geometry and edge behaviour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StructuredLight {
    /// Projector to IR camera, along the image's +u axis.
    pub baseline_m: f64,
    /// Disparity steps per pixel.
    pub subpixel: f64,
    /// A jump in depth between neighbouring pixels that makes an edge.
    pub edge_jump_m: f32,
    /// Chance that an edge pixel returns a depth between its neighbours'.
    pub flying_pixel: f64,
    /// Chance that an (other) edge pixel returns nothing.
    pub edge_dropout: f64,
}

impl StructuredLight {
    /// The Carmine 1.09 / Kinect: 7.5 cm baseline, 1/8-pixel disparity.
    pub fn carmine() -> Self {
        StructuredLight { baseline_m: 0.075, subpixel: 8.0, edge_jump_m: 0.02, flying_pixel: 0.5, edge_dropout: 0.3 }
    }
}

/// Sensor behaviour beyond the geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// σ = a + b · (z − 0.4)².
    pub sigma_a_m: f64,
    pub sigma_b: f64,
    pub dropout: f64,
    /// Largest angle between ray and surface normal that still returns.
    pub max_incidence_rad: f64,
    /// Shadows, edge pixels and quantization, or none (the clean model).
    pub structured_light: Option<StructuredLight>,
}

impl Default for DepthNoise {
    /// The clean model: noise of Nguyen, Izadi and Lovell (2012), dropouts.
    fn default() -> Self {
        DepthNoise { sigma_a_m: 0.0012, sigma_b: 0.0019, dropout: 0.003, max_incidence_rad: 80f64.to_radians(), structured_light: None }
    }
}

impl DepthNoise {
    /// A perfect sensor (for geometry tests).
    pub fn none() -> Self {
        DepthNoise { sigma_a_m: 0.0, sigma_b: 0.0, dropout: 0.0, max_incidence_rad: std::f64::consts::FRAC_PI_2, structured_light: None }
    }

    /// The structured-light model on top of the clean one.
    pub fn realistic() -> Self {
        DepthNoise { structured_light: Some(StructuredLight::carmine()), ..DepthNoise::default() }
    }

    /// Applies the model to a true depth image (`NaN`: no return), row-major
    /// `width` wide, of a camera with focal length `fx` pixels.
    pub fn apply(&self, depth: &mut [f32], width: usize, fx: f64, rng: &mut ChaCha8Rng) {
        if let Some(light) = &self.structured_light {
            shadows(depth, width, fx * light.baseline_m);
            edge_pixels(depth, width, light, rng);
        }
        let step = self.structured_light.map(|l| (fx * l.baseline_m, l.subpixel));
        for z in depth.iter_mut().filter(|z| z.is_finite()) {
            if rng.random::<f64>() < self.dropout {
                *z = f32::NAN;
                continue;
            }
            let sigma = self.sigma_a_m + self.sigma_b * (f64::from(*z) - 0.4).powi(2);
            if sigma > 0.0 {
                *z += (gaussian(rng) * sigma) as f32;
            }
            if let Some((fb, subpixel)) = step {
                let disparity = (fb / f64::from(*z) * subpixel).round() / subpixel;
                *z = if disparity > 0.0 { (fb / disparity) as f32 } else { f32::NAN };
            }
        }
    }
}

/// Removes the depth the projector cannot light. A point at column u and
/// depth z is lit from projector column u − f b / z; it is in shadow when a
/// point to its right (nearer, so with a larger disparity) is lit from a
/// column at or left of its own: that point stands in the projector's way.
fn shadows(depth: &mut [f32], width: usize, fb: f64) {
    for row in depth.chunks_mut(width) {
        let mut lit_from = f64::INFINITY;
        for u in (0..row.len()).rev() {
            let z = row[u];
            if !z.is_finite() {
                continue;
            }
            let column = u as f64 - fb / f64::from(z);
            if lit_from < column - 0.5 {
                row[u] = f32::NAN;
            } else {
                lit_from = lit_from.min(column);
            }
        }
    }
}

/// Flying pixels and dropouts across depth jumps (on the depth before
/// either, so one does not feed the next).
fn edge_pixels(depth: &mut [f32], width: usize, light: &StructuredLight, rng: &mut ChaCha8Rng) {
    let source = depth.to_vec();
    let height = source.len() / width.max(1);
    for v in 0..height {
        for u in 0..width {
            let i = v * width + u;
            let z = source[i];
            if !z.is_finite() {
                continue;
            }
            // The neighbour across the largest jump.
            let mut across: Option<f32> = None;
            for (ok, j) in [(u > 0, i.wrapping_sub(1)), (u + 1 < width, i + 1), (v > 0, i.wrapping_sub(width)), (v + 1 < height, i + width)] {
                if ok && source[j].is_finite() && (source[j] - z).abs() > light.edge_jump_m && across.is_none_or(|a| (source[j] - z).abs() > (a - z).abs()) {
                    across = Some(source[j]);
                }
            }
            let Some(other) = across else { continue };
            let draw: f64 = rng.random();
            if draw < light.flying_pixel {
                let mix = rng.random::<f32>();
                depth[i] = z + mix * (other - z);
            } else if draw < light.flying_pixel + light.edge_dropout {
                depth[i] = f32::NAN;
            }
        }
    }
}

/// A standard normal draw (Box–Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn depth_comes_in_disparity_steps_that_grow_with_depth() {
        let model = DepthNoise { sigma_a_m: 0.0, sigma_b: 0.0, dropout: 0.0, ..DepthNoise::realistic() };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut levels = |from: f32| {
            let mut depth: Vec<f32> = (0..400).map(|i| from + i as f32 * 0.0001).collect();
            model.apply(&mut depth, 400, 570.0, &mut rng);
            depth.dedup();
            depth.windows(2).map(|w| w[1] - w[0]).fold(0.0f32, f32::max)
        };
        let step_at_1m = levels(0.98);
        assert!((0.0025..0.0034).contains(&step_at_1m), "{step_at_1m}");
        let step_at_half = levels(0.49);
        assert!(step_at_half < step_at_1m / 3.0, "{step_at_half} vs {step_at_1m}");
    }

    #[test]
    fn an_object_casts_a_shadow_on_its_left_and_blurs_its_edges() {
        // A row: background at 1 m, an object at 0.8 m over columns 300..340.
        let width = 640;
        let mut depth: Vec<f32> = (0..width).map(|u| if (300..340).contains(&u) { 0.8 } else { 1.0 }).collect();
        shadows(&mut depth, width, 570.0 * 0.075);
        let holes: Vec<usize> = (0..width).filter(|&u| depth[u].is_nan()).collect();
        // The disparity difference: 42.75 / 0.8 − 42.75 / 1.0 ≈ 10.7 pixels.
        assert!((10..=11).contains(&holes.len()), "{holes:?}");
        assert!(holes.iter().all(|&u| (289..300).contains(&u)), "{holes:?}");
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut image = vec![1.0f32; width * 8];
        for row in image.chunks_mut(width) {
            row[300..340].fill(0.8);
        }
        let light = StructuredLight { flying_pixel: 1.0, edge_dropout: 0.0, ..StructuredLight::carmine() };
        edge_pixels(&mut image, width, &light, &mut rng);
        let mixed = image.iter().filter(|z| **z > 0.8 && **z < 1.0).count();
        assert!(mixed >= 8 * 2, "{mixed} mixed pixels");
    }
}
