//! Which way each product's label faces, from colour (the paper's
//! limitation 3: the label's orientation is part of the goal).
//!
//! A product's label is on its front face (`looks`). Its footprint fixes
//! its yaw up to a half turn: the label faces the object's front or its
//! back. Colour decides: the face where the label's colour is seen holds
//! it. When neither face shows the label but one of them is seen in the
//! body's colour, the label is on the other (the back of an item turned
//! round is never in view, its front is). When neither face is in view
//! (a back row behind a front one), the label is not read: `None`, never
//! a guess.
//!
//! Only the middle half of each face counts: an interleaved neighbour's
//! overlapping pack lies over a face's ends, not its middle.

use serde::Serialize;

use super::height_map::HeightMap;
use super::looks::{LabelFace, Look};
use super::{ObjectKind, PlacedObject, WorkPoint};

/// A face is in view with this many points on its middle half.
const SEEN_POINTS: u32 = 15;
/// A face shows the label when this share of its points are the label's.
const LABEL_SHARE: f64 = 0.3;
/// A point lies on a face within this distance of the face's plane.
const ON_FACE_M: f64 = 0.012;

/// How the label's yaw was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelEvidence {
    /// The label's colour was seen on the face.
    Seen,
    /// The opposite face was seen without it.
    OppositeSeen,
    /// The item stands a quarter turn round with its side to the camera
    /// and neither its label face nor the face across from it in view:
    /// the label faces along the board, `yaw` or `yaw + π`, which of the
    /// two unknown. Turned either way (an audit finding all the same); a
    /// look from beside it tells the side.
    Sideways,
}

/// A product's perceived label.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LabelReading {
    /// Yaw of the label face in the surface's shelf frame (rad, in
    /// (−π, π]): 0 faces the aisle, as a product placed at θ = 0.
    pub yaw: f64,
    pub evidence: LabelEvidence,
    /// Points seen on the label face, of the label's colour.
    pub label_points: u32,
}

/// Points on an object's front and back faces, and of the label's colour.
#[derive(Debug, Default, Clone, Copy)]
struct FaceTally {
    points: [u32; 2],
    label: [u32; 2],
    /// Points on its sides (its own ±x faces), label or not.
    sides: u32,
}

/// An object's box in the surface's shelf frame: centre, yaw's cosine and
/// sine, half extents, bottom and top above the surface.
#[derive(Debug, Clone, Copy)]
struct ObjectFrame {
    x: f64,
    y: f64,
    cos: f64,
    sin: f64,
    half_width: f64,
    half_depth: f64,
    bottom: f64,
    top: f64,
}

impl ObjectFrame {
    fn of(o: &PlacedObject) -> Self {
        let (sin, cos) = o.theta.sin_cos();
        let bottom = f64::from(o.stack) * o.height_m;
        ObjectFrame { x: o.x, y: o.y, cos, sin, half_width: o.footprint[0] / 2.0, half_depth: o.footprint[1] / 2.0, bottom, top: bottom + o.height_m }
    }
}

/// Reads the labels of the products in `objects` (one surface's, from
/// `map`) when their look has a label face. `points` are the map's points
/// (with their colours).
pub(super) fn read_labels(map: &HeightMap, points: &[WorkPoint], objects: &mut [PlacedObject], look: &Look) {
    if look.face != LabelFace::Front {
        return;
    }
    let products: Vec<usize> = (0..objects.len()).filter(|&i| objects[i].kind == ObjectKind::Product).collect();
    if products.is_empty() {
        return;
    }
    let mut tallies = vec![FaceTally::default(); objects.len()];
    let frames: Vec<ObjectFrame> = objects.iter().map(ObjectFrame::of).collect();
    for placed in &map.object_points {
        let Some(point) = points.get(placed.index as usize) else { continue };
        if !point.coloured {
            continue;
        }
        let (x, y, h) = (f64::from(placed.u) - 0.02, f64::from(placed.w) - 0.02, f64::from(placed.h));
        for &i in &products {
            let ObjectFrame { x: cx, y: cy, cos, sin, half_width: hw, half_depth: hd, bottom, top } = frames[i];
            if h < bottom + 0.01 || h > top - 0.005 {
                continue;
            }
            let (dx, dy) = (x - cx, y - cy);
            // Into the object's own axes (x along its width, y into it).
            let (lx, ly) = (dx * cos + dy * sin, -dx * sin + dy * cos);
            if ly.abs() <= hd / 2.0 && (lx.abs() - hw).abs() <= ON_FACE_M {
                tallies[i].sides += 1;
                continue;
            }
            if lx.abs() > hw / 2.0 || ly.abs() > hd + ON_FACE_M {
                continue;
            }
            let face = if (ly + hd).abs() <= ON_FACE_M {
                0
            } else if (ly - hd).abs() <= ON_FACE_M {
                1
            } else {
                continue;
            };
            tallies[i].points[face] += 1;
            if look.is_label(point.rgb) {
                tallies[i].label[face] += 1;
            }
        }
    }
    for &i in &products {
        objects[i].label = reading(&tallies[i], objects[i].theta);
    }
}

/// The label's yaw from one object's faces: front (0) or back (1).
fn reading(t: &FaceTally, theta: f64) -> Option<LabelReading> {
    let shows = |f: usize| t.points[f] >= SEEN_POINTS && f64::from(t.label[f]) >= LABEL_SHARE * f64::from(t.points[f]);
    let yaw_of = |f: usize| normalise(theta + if f == 0 { 0.0 } else { std::f64::consts::PI });
    let read = |f: usize, evidence| Some(LabelReading { yaw: yaw_of(f), evidence, label_points: t.label[f] });
    match (shows(0), shows(1)) {
        (true, false) => read(0, LabelEvidence::Seen),
        (false, true) => read(1, LabelEvidence::Seen),
        // Both: the one with more of the label's colour.
        (true, true) => read(if t.label[0] >= t.label[1] { 0 } else { 1 }, LabelEvidence::Seen),
        (false, false) => {
            let seen = |f: usize| t.points[f] >= SEEN_POINTS;
            match (seen(0), seen(1)) {
                (true, false) => read(1, LabelEvidence::OppositeSeen),
                (false, true) => read(0, LabelEvidence::OppositeSeen),
                (false, false) if t.sides >= SEEN_POINTS && theta.sin().abs() > 0.7 => read(0, LabelEvidence::Sideways),
                // Neither in view, or both seen without it (no label:
                // another product's look): nothing to read.
                _ => None,
            }
        }
    }
}

/// An angle in (−π, π].
pub fn normalise(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_label_is_where_its_colour_is_or_across_from_a_plain_face() {
        let front = FaceTally { points: [400, 0], label: [380, 0], sides: 0 };
        let turned = FaceTally { points: [400, 0], label: [3, 0], sides: 0 };
        let hidden = FaceTally { points: [4, 0], label: [0, 0], sides: 0 };
        let r = reading(&front, 0.0).unwrap();
        assert_eq!((r.yaw, r.evidence), (0.0, LabelEvidence::Seen));
        let r = reading(&turned, 0.0).unwrap();
        assert!((r.yaw - std::f64::consts::PI).abs() < 1e-9 && r.evidence == LabelEvidence::OppositeSeen, "{r:?}");
        assert_eq!(reading(&hidden, 0.0), None);
        // An item turned a quarter, its local back face towards the camera
        // and showing the label.
        let side = FaceTally { points: [0, 200], label: [0, 150], sides: 0 };
        let r = reading(&side, std::f64::consts::FRAC_PI_2).unwrap();
        assert!((r.yaw + std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{r:?}");
        // Its side to the camera, neither end in view: turned, the way
        // unknown; the same unseen with nothing of it in view.
        let side_on = FaceTally { points: [0, 0], label: [0, 0], sides: 900 };
        let r = reading(&side_on, std::f64::consts::FRAC_PI_2).unwrap();
        assert_eq!(r.evidence, LabelEvidence::Sideways);
        assert_eq!(reading(&side_on, 0.0), None);
    }
}
