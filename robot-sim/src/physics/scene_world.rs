//! A simulated scene as a physics world and back: the shelf unit's boards
//! and lips and the scene's fixtures fixed, its products dynamic, all in
//! `base_link` (where the scene places its solids). After the world has
//! moved, each product's pose is written back to the scene, upright ones
//! as position and yaw, tipped ones with their whole pose; a product that
//! left its board (fell off, or to the floor) leaves the scene.

use nalgebra::{Isometry3, Point3, Vector3};
use protocol::Product;

use super::world::{ItemId, PhysicsWorld};
use crate::scene::Scene;

/// Under this lean an item counts as exactly upright (its pose is kept as
/// position and yaw); above it the whole pose is kept. Not more: each
/// motion rebuilds the world from the scene, and an item stood upright
/// again leaned again by the same small angle, moving its centre each
/// time. A candy bag leaning 0.1° crept 0.17 mm a motion, 4 mm over a task.
const UPRIGHT_RAD: f64 = 1e-6;

/// The world of `scene`, and for each of its objects (in order) its item.
pub fn world_of(scene: &Scene) -> (PhysicsWorld, Vec<ItemId>) {
    let mut world = PhysicsWorld::new();
    let u = &scene.unit;
    for board in 0..u.board_tops_m.len() {
        let frame = u.shelf_frame(board);
        world.add_board(&frame, u.width_m, u.depth_m, u.board_thickness_m);
        if u.lip_m > 0.0 {
            let lip = frame * Isometry3::translation(u.width_m / 2.0, 0.005, u.lip_m / 2.0);
            world.add_fixed_box(&lip, [u.width_m / 2.0, 0.005, u.lip_m / 2.0]);
        }
    }
    for f in &scene.fixtures {
        world.add_fixed_box(&f.pose, f.half_extents);
    }
    let items = scene.objects.iter().map(|o| world.add_item(&o.product, &(u.shelf_frame(o.board) * o.centre_in_shelf()))).collect();
    (world, items)
}

/// What became of an item written back to the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Landed {
    /// On board `board` (directly or on others), at scene index `index`.
    OnBoard { board: usize, index: usize },
    /// Off every board: it fell.
    Fell,
}

/// The board an item whose centre is at `centre` (base_link) rests on or
/// above: the highest board top below its lowest point, if the item is
/// over that board's footprint.
fn board_under(scene: &Scene, product: &Product, centre: &Isometry3<f64>) -> Option<usize> {
    let u = &scene.unit;
    let lowest = centre.translation.z - lowest_extent(product, centre);
    let board = (0..u.board_tops_m.len()).filter(|&b| u.board_tops_m[b] <= lowest + 0.01).max_by(|a, b| u.board_tops_m[*a].total_cmp(&u.board_tops_m[*b]))?;
    let local = u.shelf_frame(board).inverse() * Point3::from(centre.translation.vector);
    let margin = 0.01;
    ((-margin..=u.width_m + margin).contains(&local.x) && (-margin..=u.depth_m + margin).contains(&local.y)).then_some(board)
}

/// How far below its centre an item reaches, posed as `centre`.
fn lowest_extent(product: &Product, centre: &Isometry3<f64>) -> f64 {
    let half = Vector3::new(product.width_m, product.depth_m, product.height_m) / 2.0;
    let r = centre.rotation.to_rotation_matrix();
    (0..3).map(|i| (r[(2, i)] * half[i]).abs()).sum()
}

/// Writes the world's poses of `items` back to the scene's objects (the
/// same order as [`world_of`] gave them). Those that fell leave the scene
/// when `drop_fallen` (at the end of an operation); else they keep their
/// last pose on a board (during one, so that indices hold). Returns what
/// became of each.
pub fn write_back(world: &PhysicsWorld, items: &[ItemId], scene: &mut Scene, drop_fallen: bool) -> Vec<Landed> {
    let mut landed = Vec::with_capacity(items.len());
    for (index, item) in items.iter().enumerate() {
        let centre = world.pose(*item);
        let product = scene.objects[index].product.clone();
        match board_under(scene, &product, &centre) {
            Some(board) => {
                set_pose(scene, index, board, &centre, world.tilt_rad(*item));
                landed.push(Landed::OnBoard { board, index });
            }
            None => {
                if drop_fallen {
                    let t = centre.translation.vector;
                    tracing::debug!(product = %product.name, x = t.x, y = t.y, z = t.z, "an item fell off its board");
                }
                landed.push(Landed::Fell)
            }
        }
    }
    if !drop_fallen {
        return landed;
    }
    let mut removed = 0;
    for (i, l) in landed.iter_mut().enumerate() {
        match l {
            Landed::OnBoard { index, .. } => *index -= removed,
            Landed::Fell => {
                scene.objects.remove(i - removed);
                removed += 1;
            }
        }
    }
    landed
}

/// The stack level of object `index` from where it rests: 0 on the board,
/// else one above the object under its centre.
pub fn restack(scene: &mut Scene, index: usize) {
    let o = scene.objects[index].clone();
    let below = scene
        .objects
        .iter()
        .enumerate()
        .filter(|(j, b)| *j != index && b.board == o.board && (b.x - o.x).abs() < b.product.width_m / 2.0 && (b.y - o.y).abs() < b.product.depth_m / 2.0)
        .filter(|(_, b)| b.z < o.z)
        .max_by(|a, b| a.1.z.total_cmp(&b.1.z));
    scene.objects[index].stack = match below {
        Some((_, b)) if o.z > 0.01 => b.stack + 1,
        _ => 0,
    };
}

/// Puts object `index` at `centre` (base_link) on `board`.
fn set_pose(scene: &mut Scene, index: usize, board: usize, centre: &Isometry3<f64>, tilt_rad: f64) {
    let local = scene.unit.shelf_frame(board).inverse() * centre;
    let o = &mut scene.objects[index];
    let (_, _, yaw) = local.rotation.euler_angles();
    o.board = board;
    o.x = local.translation.x;
    o.y = local.translation.y;
    o.theta = yaw;
    if tilt_rad < UPRIGHT_RAD {
        o.z = local.translation.z - o.product.height_m / 2.0;
        o.settled = None;
    } else {
        o.z = local.translation.z - lowest_extent(&o.product, &local);
        o.settled = Some(local);
    }
}
