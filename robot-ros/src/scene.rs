//! The planning scene as MoveIt carries it: the world's solids as
//! `moveit_msgs/CollisionObject`s of a `PlanningSceneWorld`, in
//! `base_link`. Boards are `board-<k>`, objects `object-<i>` (their index
//! in the planning scene); a soft pack's type key is `soft`. A rounded box
//! (a bag) is a BOX whose type db carries its border radius; a pyramid a
//! convex mesh.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;

use super::msgs::geometry_msgs::Point;
use super::msgs::moveit_msgs::{CollisionObject, PlanningSceneWorld};
use super::msgs::object_recognition_msgs::ObjectType;
use super::msgs::octomap_msgs::OctomapWithPose;
use super::msgs::shape_msgs::{Mesh, MeshTriangle, SolidPrimitive};
use super::msgs::std_msgs::Header;
use super::tf::{isometry_of_pose, pose_of};
use robot_agent::devices::Obstacles;
use robot_agent::solids::Solid;

const BOX: u8 = 1;
const CYLINDER: u8 = 3;
const CONE: u8 = 4;

/// ROS cylinders and cones stand along z; parry's along y.
fn parry_axis_to_ros() -> Isometry3<f64> {
    Isometry3::from_parts(Default::default(), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2))
}

fn collision_object(solid: &Solid, soft: bool, header: &Header) -> Option<CollisionObject> {
    let pose = solid.pose.cast::<f64>();
    let id = solid.object.map_or_else(String::new, |i| format!("object-{i}"));
    let mut object = CollisionObject {
        header: header.clone(),
        pose: pose_of(&Isometry3::identity()),
        id,
        r#type: ObjectType { key: if soft { "soft".into() } else { String::new() }, db: String::new() },
        operation: 0,
        ..Default::default()
    };
    let shape = &solid.shape;
    if let Some(c) = shape.as_cuboid() {
        let h = c.half_extents.cast::<f64>();
        object.primitives.push(SolidPrimitive { r#type: BOX, dimensions: vec![2.0 * h.x, 2.0 * h.y, 2.0 * h.z] });
        object.primitive_poses.push(pose_of(&pose));
    } else if let Some(r) = shape.as_round_cuboid() {
        let h = r.inner_shape.half_extents.cast::<f64>();
        let b = f64::from(r.border_radius);
        object.primitives.push(SolidPrimitive { r#type: BOX, dimensions: vec![2.0 * (h.x + b), 2.0 * (h.y + b), 2.0 * (h.z + b)] });
        object.primitive_poses.push(pose_of(&pose));
        object.r#type.db = format!("{{\"border_radius\": {b}}}");
    } else if let Some(c) = shape.as_cylinder() {
        object.primitives.push(SolidPrimitive { r#type: CYLINDER, dimensions: vec![2.0 * f64::from(c.half_height), f64::from(c.radius)] });
        object.primitive_poses.push(pose_of(&(pose * parry_axis_to_ros())));
    } else if let Some(c) = shape.as_cone() {
        object.primitives.push(SolidPrimitive { r#type: CONE, dimensions: vec![2.0 * f64::from(c.half_height), f64::from(c.radius)] });
        object.primitive_poses.push(pose_of(&(pose * parry_axis_to_ros())));
    } else if let Some(hull) = shape.as_convex_polyhedron() {
        let (vertices, triangles) = hull.to_trimesh();
        object.meshes.push(Mesh {
            triangles: triangles.into_iter().map(|t| MeshTriangle { vertex_indices: t }).collect(),
            vertices: vertices.iter().map(|p| Point { x: f64::from(p.x), y: f64::from(p.y), z: f64::from(p.z) }).collect(),
        });
        object.mesh_poses.push(pose_of(&pose));
    } else {
        return None;
    }
    Some(object)
}

/// The planning scene's world for `obstacles`, stamped `header`.
pub fn world_of(obstacles: &Obstacles, header: Header) -> PlanningSceneWorld {
    let mut boards = 0;
    let collision_objects = obstacles
        .solids
        .iter()
        .filter_map(|solid| {
            let soft = solid.object.is_some_and(|i| obstacles.soft.contains(&i));
            let mut object = collision_object(solid, soft, &header)?;
            if solid.object.is_none() {
                object.id = format!("board-{boards}");
                boards += 1;
            }
            Some(object)
        })
        .collect();
    PlanningSceneWorld { collision_objects, octomap: OctomapWithPose { header: header.clone(), ..Default::default() } }
}

/// The obstacles a planning scene's world holds (shapes it cannot carry
/// are left out, with a warning).
pub fn obstacles_of(world: &PlanningSceneWorld) -> Obstacles {
    let mut solids = Vec::new();
    let mut soft = Vec::new();
    let mut objects = 0;
    for object in &world.collision_objects {
        let index = object.id.strip_prefix("object-").and_then(|i| i.parse::<usize>().ok());
        if let Some(i) = index {
            objects = objects.max(i + 1);
            if object.r#type.key == "soft" {
                soft.push(i);
            }
        }
        let frame = isometry_of_pose(&object.pose);
        let border = object.r#type.db.split(':').nth(1).and_then(|v| v.trim().trim_end_matches('}').trim().parse::<f32>().ok());
        for (primitive, pose) in object.primitives.iter().zip(&object.primitive_poses) {
            let pose = frame * isometry_of_pose(pose);
            let d = |k: usize| primitive.dimensions.get(k).copied().unwrap_or(0.0) as f32;
            let (shape, pose) = match primitive.r#type {
                BOX => match border {
                    Some(b) => (SharedShape::round_cuboid(d(0) / 2.0 - b, d(1) / 2.0 - b, d(2) / 2.0 - b, b), pose),
                    None => (SharedShape::cuboid(d(0) / 2.0, d(1) / 2.0, d(2) / 2.0), pose),
                },
                CYLINDER => (SharedShape::cylinder(d(0) / 2.0, d(1)), pose * parry_axis_to_ros().inverse()),
                CONE => (SharedShape::cone(d(0) / 2.0, d(1)), pose * parry_axis_to_ros().inverse()),
                other => {
                    tracing::warn!(object = %object.id, shape = other, "a collision primitive the planner does not model");
                    continue;
                }
            };
            solids.push(Solid { shape, pose: pose.cast::<f32>(), object: index });
        }
        for (mesh, pose) in object.meshes.iter().zip(&object.mesh_poses) {
            let points: Vec<Point3<f32>> = mesh.vertices.iter().map(|p| Point3::new(p.x as f32, p.y as f32, p.z as f32)).collect();
            match SharedShape::convex_hull(&points) {
                Some(shape) => solids.push(Solid { shape, pose: (frame * isometry_of_pose(pose)).cast::<f32>(), object: index }),
                None => tracing::warn!(object = %object.id, "a collision mesh with no volume"),
            }
        }
    }
    Obstacles { solids, objects, soft }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;
    use protocol::{Product, Shape};
    use robot_agent::solids::product_shape;

    /// Every product's shape comes back as the same solid: points inside
    /// and outside agree.
    #[test]
    fn the_planning_scene_carries_every_solid() {
        let products = [
            Product::new("box", Shape::Box, 0.1, 0.05, 0.2).unwrap(),
            Product::new("can", Shape::Cylinder, 0.07, 0.07, 0.12).unwrap(),
            Product::new("cone", Shape::Cone, 0.06, 0.06, 0.1).unwrap(),
            Product::new("pyramid", Shape::SquarePyramid, 0.08, 0.08, 0.1).unwrap(),
            Product::new("bag", Shape::SoftPack, 0.15, 0.05, 0.2).unwrap(),
        ];
        let place = Isometry3::from_parts(Translation3::new(0.7, 0.1, 0.9), UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7));
        let mut solids = vec![Solid { shape: SharedShape::cuboid(0.5, 0.2, 0.01), pose: Isometry3::translation(0.8, 0.0, 0.8), object: None }];
        for (i, p) in products.iter().enumerate() {
            let (shape, local) = product_shape(p);
            solids.push(Solid { shape, pose: place.cast::<f32>() * local, object: Some(i) });
        }
        let obstacles = Obstacles { solids: solids.clone(), objects: products.len(), soft: vec![4] };
        let back = obstacles_of(&world_of(&obstacles, Header::default()));
        assert_eq!((back.objects, back.soft.clone(), back.solids.len()), (5, vec![4], 6));
        for (a, b) in solids.iter().zip(&back.solids) {
            assert_eq!(a.object, b.object);
            for k in 0..400 {
                let f = k as f32;
                let probe = Point3::new(0.7 + (f * 0.37).sin() * 0.12, 0.1 + (f * 0.71).cos() * 0.12, 0.9 + (f * 1.3).sin() * 0.12);
                let inside_a = a.shape.contains_point(&a.pose, &probe);
                let inside_b = b.shape.contains_point(&b.pose, &probe);
                let margin = a.shape.distance_to_point(&a.pose, &probe, true);
                assert!(inside_a == inside_b || margin < 1e-3, "{:?} at {probe:?}", a.object);
            }
        }
    }
}
