//! A small TF buffer: the transforms of `/tf` and `/tf_static`, looked
//! up along the frame tree at a stamp (the nearest transform no later
//! than it, as the frames here change stepwise when a motion ends).

use std::collections::{HashMap, VecDeque};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::msgs::geometry_msgs::{Pose, Transform, TransformStamped};
use super::time::ros_time_to_secs;

/// How many transforms each frame keeps.
const HISTORY: usize = 200;

fn isometry(x: f64, y: f64, z: f64, q: &super::msgs::geometry_msgs::Quaternion) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z)))
}

fn quaternion_of(iso: &Isometry3<f64>) -> super::msgs::geometry_msgs::Quaternion {
    let q = iso.rotation;
    super::msgs::geometry_msgs::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
}

pub fn isometry_of_transform(t: &Transform) -> Isometry3<f64> {
    isometry(t.translation.x, t.translation.y, t.translation.z, &t.rotation)
}

pub fn transform_of(iso: &Isometry3<f64>) -> Transform {
    let v = iso.translation.vector;
    Transform { translation: super::msgs::geometry_msgs::Vector3 { x: v.x, y: v.y, z: v.z }, rotation: quaternion_of(iso) }
}

pub fn isometry_of_pose(p: &Pose) -> Isometry3<f64> {
    isometry(p.position.x, p.position.y, p.position.z, &p.orientation)
}

pub fn pose_of(iso: &Isometry3<f64>) -> Pose {
    let v = iso.translation.vector;
    Pose { position: super::msgs::geometry_msgs::Point { x: v.x, y: v.y, z: v.z }, orientation: quaternion_of(iso) }
}

struct Edge {
    stamp_s: f64,
    parent: String,
    child_in_parent: Isometry3<f64>,
}

/// The frame tree as heard.
#[derive(Default)]
pub struct TfBuffer {
    edges: HashMap<String, VecDeque<Edge>>,
}

impl TfBuffer {
    /// Adds one transform; a static one is valid at every stamp.
    pub fn insert(&mut self, t: &TransformStamped, is_static: bool) {
        let stamp_s = if is_static { f64::NEG_INFINITY } else { ros_time_to_secs(&t.header.stamp) };
        let child = t.child_frame_id.trim_start_matches('/').to_owned();
        let edge = Edge { stamp_s, parent: t.header.frame_id.trim_start_matches('/').to_owned(), child_in_parent: isometry_of_transform(&t.transform) };
        let history = self.edges.entry(child).or_default();
        if is_static {
            history.clear();
        }
        // Keep the history in stamp order (transforms may arrive late).
        let at = history.iter().rposition(|e| e.stamp_s <= edge.stamp_s).map_or(0, |i| i + 1);
        history.insert(at, edge);
        if history.len() > HISTORY {
            history.pop_front();
        }
    }

    /// `frame` in its root's frame at `at` (seconds; `None`: the latest),
    /// with the root's name and how far the chain is known: the earliest
    /// of its edges' newest stamps.
    fn to_root(&self, frame: &str, at: Option<f64>) -> Option<(String, Isometry3<f64>, f64)> {
        let mut pose = Isometry3::identity();
        let mut name = frame.trim_start_matches('/').to_owned();
        let mut known_until = f64::INFINITY;
        for _ in 0..64 {
            let Some(history) = self.edges.get(&name) else { return Some((name, pose, known_until)) };
            let edge = match at {
                None => history.back()?,
                Some(t) => history.iter().rev().find(|e| e.stamp_s <= t + 1e-6)?,
            };
            pose = edge.child_in_parent * pose;
            // A static edge (stamped −∞) is known at every stamp.
            let newest = history.back().map_or(f64::NEG_INFINITY, |e| if e.stamp_s == f64::NEG_INFINITY { f64::INFINITY } else { e.stamp_s });
            known_until = known_until.min(newest);
            name.clone_from(&edge.parent);
        }
        None
    }

    /// `source` in `target`'s frame, at `at` or the latest; with how far
    /// the chain is known (the earliest newest stamp of its moving edges;
    /// +∞ for static ones only): a lookup at a stamp beyond it may miss a
    /// transform still on its way.
    pub fn lookup(&self, target: &str, source: &str, at: Option<f64>) -> Option<(Isometry3<f64>, f64)> {
        let (root_s, source_in_root, a) = self.to_root(source, at)?;
        let (root_t, target_in_root, b) = self.to_root(target, at)?;
        (root_s == root_t).then(|| (target_in_root.inverse() * source_in_root, a.min(b)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::std_msgs::Header;
    use nalgebra::Vector3;
    use roslibrust::codegen::integral_types::Time;

    fn edge(parent: &str, child: &str, secs: i32, iso: Isometry3<f64>) -> TransformStamped {
        TransformStamped {
            header: Header { seq: 0, stamp: Time { secs, nsecs: 0 }, frame_id: parent.into() },
            child_frame_id: child.into(),
            transform: transform_of(&iso),
        }
    }

    #[test]
    fn a_chain_composes_at_the_stamp_asked() {
        let mut tf = TfBuffer::default();
        let up = |z: f64| Isometry3::translation(0.0, 0.0, z);
        tf.insert(&edge("base_link", "torso", 10, up(0.1)), false);
        tf.insert(&edge("base_link", "torso", 20, up(0.3)), false);
        let turn = Isometry3::rotation(Vector3::z() * 0.5) * Isometry3::translation(0.2, 0.0, 0.0);
        tf.insert(&edge("torso", "camera", 0, turn), true);
        let (at_15, known_until) = tf.lookup("base_link", "camera", Some(15.0)).unwrap();
        assert!((at_15.translation.vector - (up(0.1) * turn).translation.vector).norm() < 1e-9);
        assert_eq!(known_until, 20.0);
        let (latest, _) = tf.lookup("base_link", "camera", None).unwrap();
        assert!((latest.translation.z - 0.3).abs() < 1e-9);
        let (back, _) = tf.lookup("camera", "base_link", None).unwrap();
        assert!((back * latest).translation.vector.norm() < 1e-9);
        assert!(tf.lookup("base_link", "camera", Some(5.0)).is_none(), "nothing known that early");
        tf.insert(&edge("map", "shelf", 0, up(1.0)), true);
        assert!(tf.lookup("base_link", "shelf", None).is_none(), "no path between two trees");
    }
}
