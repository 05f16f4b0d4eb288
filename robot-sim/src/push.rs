//! How the simulated arm moves items without holding them: a released
//! solid pushed off a neighbour it overlaps, and a released item slid by
//! the fingers moving into it until it touches another (and slides along
//! it, as a pushed can rolls off its neighbour).

use nalgebra::{Isometry3, Vector3};
use protocol::Shape;

use super::scene::{Scene, SceneObject};
use robot_agent::motion::collision::ArmBody;
use robot_agent::motion::kinematics::ArmJoints;

/// A released item `i` that would overlap a neighbour on its level is
/// pushed off it (solids do not interpenetrate; a soft pack gives way
/// instead, which interleaving relies on).
pub fn separate(scene: &mut Scene, i: usize) {
    if scene.objects[i].product.shape == Shape::SoftPack {
        return;
    }
    for _ in 0..4 {
        let me = scene.objects[i].clone();
        let Some(other) = scene
            .objects
            .iter()
            .enumerate()
            .find(|(j, o)| *j != i && o.board == me.board && o.stack == me.stack && footprints_overlap(&me, o))
            .map(|(_, o)| o.clone())
        else {
            return;
        };
        let (dx, dy) = (me.x - other.x, me.y - other.y);
        let d = dx.hypot(dy).max(1e-9);
        let round = matches!(me.product.shape, Shape::Cylinder | Shape::Cone) && matches!(other.product.shape, Shape::Cylinder | Shape::Cone);
        let o = &mut scene.objects[i];
        if round {
            let overlap = (me.product.width_m + other.product.width_m) / 2.0 - d + 0.0005;
            o.x += dx / d * overlap;
            o.y += dy / d * overlap;
        } else {
            // Boxes: out along the axis of least overlap.
            let ox = (me.product.width_m + other.product.width_m) / 2.0 - dx.abs() + 0.0005;
            let oy = (me.product.depth_m + other.product.depth_m) / 2.0 - dy.abs() + 0.0005;
            if ox < oy {
                o.x += ox * dx.signum();
            } else {
                o.y += oy * dy.signum();
            }
        }
    }
}

/// Slides the released item `i`, which the gripper moved into from `from`
/// to `to` (arm at `q`), by the gripper's horizontal step, until it
/// touches another object.
pub fn push_released(scene: &mut Scene, i: usize, body: &ArmBody, torso: f64, q: &ArmJoints, from: &Isometry3<f64>, to: &Isometry3<f64>) {
    let step = to.translation.vector - from.translation.vector;
    let step = Vector3::new(step.x, step.y, 0.0);
    if step.norm() < 1e-9 {
        return;
    }
    let solids = scene.solids();
    let Some(item) = solids.iter().find(|s| s.object == Some(i)) else { return };
    // Only a gripper moving into the item pushes it: along a contact
    // normal within 60° of the step. Sliding past it or backing off
    // leaves it where it is.
    let normals = body.push_normals(torso, q, item);
    if !normals.iter().any(|n| n.dot(&step) >= 0.5 * step.norm()) {
        return;
    }
    let frame = scene.unit.shelf_frame(scene.objects[i].board);
    // Slide along the step; on meeting another item, keep sliding along it
    // (the step less its part into the blocker).
    let mut remaining = frame.inverse_transform_vector(&step);
    for _ in 0..3 {
        if remaining.xy().norm() < 1e-5 {
            break;
        }
        let (x0, y0) = (scene.objects[i].x, scene.objects[i].y);
        let blocker = |scene: &Scene, t: f64| {
            let mut moved = scene.objects[i].clone();
            moved.x = x0 + remaining.x * t;
            moved.y = y0 + remaining.y * t;
            scene
                .objects
                .iter()
                .enumerate()
                .find(|(j, other)| *j != i && other.board == moved.board && other.stack == moved.stack && footprints_overlap(&moved, other))
                .map(|(_, o)| (o.x, o.y))
        };
        let Some(_) = blocker(scene, 1.0) else {
            let o = &mut scene.objects[i];
            o.x = x0 + remaining.x;
            o.y = y0 + remaining.y;
            break;
        };
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..16 {
            let mid = (lo + hi) / 2.0;
            if blocker(scene, mid).is_some() {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let (bx, by) = blocker(scene, hi).expect("blocked at the contact");
        let o = &mut scene.objects[i];
        o.x = x0 + remaining.x * lo;
        o.y = y0 + remaining.y * lo;
        let left = remaining * (1.0 - lo);
        let normal = Vector3::new(o.x - bx, o.y - by, 0.0);
        let normal = if normal.norm() > 1e-9 { normal.normalize() } else { break };
        let into = left.dot(&normal);
        remaining = if into < 0.0 { left - normal * into } else { left };
    }
}

/// Footprints (discs for round products, boxes square to the shelf
/// otherwise) overlapping by more than half a millimetre.
pub fn footprints_overlap(a: &SceneObject, b: &SceneObject) -> bool {
    let round = |o: &SceneObject| matches!(o.product.shape, Shape::Cylinder | Shape::Cone);
    let slack = 0.0005;
    if round(a) && round(b) {
        return (a.x - b.x).hypot(a.y - b.y) < (a.product.width_m + b.product.width_m) / 2.0 - slack;
    }
    (a.x - b.x).abs() < (a.product.width_m + b.product.width_m) / 2.0 - slack && (a.y - b.y).abs() < (a.product.depth_m + b.product.depth_m) / 2.0 - slack
}
