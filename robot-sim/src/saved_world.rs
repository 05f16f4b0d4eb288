//! The simulated stores in a file, so a demo stopped and started again on
//! the same data folder finds its shelves as it left them (a real store's
//! shelves do not empty when the fleet restarts).
//!
//! The file is JSON, tagged with [`FORMAT`]: each shelf location's unit
//! and the products standing on it (pose, stack, and how the physics world
//! left them when not upright), and what the shortcut robots placed. It is
//! written whole to a temporary file and renamed over the old one, so a
//! process killed mid-write leaves the previous world, never half of one.
//! A file that does not parse or holds impossible values is an error: the
//! caller sets it aside and starts with empty shelves.

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use protocol::{Product, Slot, StoreId, Validate};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::handles::Handle;
use super::scene::{Scene, SceneObject, ShelfUnit};
use super::world::{lock, ShelfKey, SimWorld};

/// The file's format tag; a file with another is refused, not guessed at.
pub const FORMAT: &str = "shelf-fleet-sim-world/1";

/// Why a saved world could not be read.
#[derive(Debug, Error)]
pub enum SavedWorldError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a saved world: {0}")]
    Parse(#[from] serde_json::Error),
    #[error("a saved world of format {found:?}, this simulator reads {FORMAT:?}")]
    Format { found: String },
    #[error("impossible saved world: {0}")]
    Invalid(String),
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedWorld {
    format: String,
    /// What the shortcut robots placed, by shelf location.
    shortcut: Vec<SavedShelf>,
    /// The scenes the robots with arms work on.
    scenes: Vec<SavedScene>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq, PartialOrd, Ord)]
#[serde(deny_unknown_fields)]
struct SavedKey {
    store: StoreId,
    aisle: u16,
    bay: u16,
    board: u8,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedShelf {
    key: SavedKey,
    items: Vec<Slot>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedScene {
    key: SavedKey,
    unit: ShelfUnit,
    objects: Vec<SavedObject>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedObject {
    product: Product,
    board: usize,
    x: f64,
    y: f64,
    z: f64,
    theta: f64,
    stack: u8,
    id: u64,
    /// The centre's pose when not upright: translation, then the
    /// rotation's quaternion (i, j, k, w).
    settled: Option<([f64; 3], [f64; 4])>,
    /// Its handle (files written before handles have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    handle: Option<Handle>,
}

fn key_of(key: &ShelfKey) -> SavedKey {
    SavedKey { store: key.0.clone(), aisle: key.1, bay: key.2, board: key.3 }
}

fn shelf_key(key: SavedKey) -> ShelfKey {
    (key.store, key.aisle, key.bay, key.board)
}

impl SimWorld {
    /// The shelves as the file holds them (deterministic: sorted by
    /// location and slot, so an unchanged world gives the same text).
    pub fn to_saved_json(&self) -> String {
        let mut shortcut: Vec<SavedShelf> = self
            .shelves()
            .iter()
            .filter(|(_, items)| !items.is_empty())
            .map(|(key, items)| {
                let mut items: Vec<Slot> = items.values().copied().collect();
                items.sort_by_key(|s| (s.row, s.column, s.stack));
                SavedShelf { key: key_of(key), items }
            })
            .collect();
        shortcut.sort_by(|a, b| a.key.cmp(&b.key));
        let scenes_now: Vec<(ShelfKey, Arc<Mutex<Scene>>)> = lock(&self.scenes).iter().map(|(k, s)| (k.clone(), s.clone())).collect();
        let mut scenes: Vec<SavedScene> = scenes_now
            .into_iter()
            .map(|(key, scene)| {
                let scene = lock(&scene);
                let objects = scene.objects.iter().map(saved_object).collect();
                SavedScene { key: key_of(&key), unit: scene.unit.clone(), objects }
            })
            .collect();
        scenes.sort_by(|a, b| a.key.cmp(&b.key));
        serde_json::to_string_pretty(&SavedWorld { format: FORMAT.into(), shortcut, scenes }).expect("a world serializes")
    }

    /// A world from [`Self::to_saved_json`]'s text.
    pub fn from_saved_json(text: &str) -> Result<SimWorld, SavedWorldError> {
        let saved: SavedWorld = serde_json::from_str(text)?;
        if saved.format != FORMAT {
            return Err(SavedWorldError::Format { found: saved.format });
        }
        let world = SimWorld::new();
        for shelf in saved.shortcut {
            let mut items = HashMap::new();
            for slot in shelf.items {
                if ![slot.x, slot.y, slot.z, slot.theta].iter().all(|v| v.is_finite()) {
                    return Err(SavedWorldError::Invalid(format!("a slot of {:?} is not finite", shelf.key)));
                }
                items.insert((slot.row, slot.column, slot.stack), slot);
            }
            world.shelves().insert(shelf_key(shelf.key), items);
        }
        for saved_scene in saved.scenes {
            let scene = restored_scene(&saved_scene).map_err(|e| SavedWorldError::Invalid(format!("{:?}: {e}", saved_scene.key)))?;
            lock(&world.scenes).insert(shelf_key(saved_scene.key), Arc::new(Mutex::new(scene)));
        }
        Ok(world)
    }

    /// Writes the world to `path` if its text differs from `last` (the
    /// text last written); returns the text now in the file.
    pub fn save_if_changed(&self, path: &Path, last: Option<&str>) -> std::io::Result<String> {
        let text = self.to_saved_json();
        if last != Some(text.as_str()) {
            let temporary = path.with_extension("json.tmp");
            std::fs::write(&temporary, &text)?;
            std::fs::rename(&temporary, path)?;
        }
        Ok(text)
    }

    /// The world saved in `path`; `None` when there is no file.
    pub fn load(path: &Path) -> Result<Option<(SimWorld, String)>, SavedWorldError> {
        let text = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        Ok(Some((SimWorld::from_saved_json(&text)?, text)))
    }

    /// Items standing on the shelves (every board, every shelf location).
    pub fn items_on_shelves(&self) -> usize {
        let shortcut: usize = self.shelves().values().map(HashMap::len).sum();
        let scenes: Vec<Arc<Mutex<Scene>>> = lock(&self.scenes).values().cloned().collect();
        shortcut + scenes.iter().map(|s| lock(s).objects.len()).sum::<usize>()
    }
}

fn saved_object(o: &SceneObject) -> SavedObject {
    let settled = o.settled.map(|pose| {
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion();
        ([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
    });
    SavedObject { product: o.product.clone(), board: o.board, x: o.x, y: o.y, z: o.z, theta: o.theta, stack: o.stack, id: o.id, settled, handle: o.handle }
}

fn restored_scene(saved: &SavedScene) -> Result<Scene, String> {
    let u = &saved.unit;
    let sizes = [u.width_m, u.depth_m, u.board_thickness_m, u.lip_m, u.distance_m, u.lateral_m];
    if !sizes.iter().chain(&u.board_tops_m).all(|v| v.is_finite()) || u.width_m <= 0.0 || u.depth_m <= 0.0 || u.board_tops_m.is_empty() {
        return Err("the shelf unit's sizes are impossible".into());
    }
    let unit = u.clone();
    let mut objects = Vec::with_capacity(saved.objects.len());
    for o in &saved.objects {
        o.product.validate().map_err(|e| format!("object {}: {e}", o.id))?;
        if o.board >= unit.board_tops_m.len() {
            return Err(format!("object {} stands on board {}, the unit has {}", o.id, o.board, unit.board_tops_m.len()));
        }
        if ![o.x, o.y, o.z, o.theta].iter().all(|v| v.is_finite()) {
            return Err(format!("object {} is not at a finite pose", o.id));
        }
        let settled = match o.settled {
            None => None,
            Some((t, [i, j, k, w])) => {
                let norm = (i * i + j * j + k * k + w * w).sqrt();
                if !t.iter().all(|v| v.is_finite()) || !norm.is_finite() || norm < 1e-6 {
                    return Err(format!("object {}'s settled pose is impossible", o.id));
                }
                Some(Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), UnitQuaternion::from_quaternion(Quaternion::new(w, i, j, k))))
            }
        };
        if let Some(handle) = &o.handle {
            handle.check(&o.product).map_err(|e| format!("object {}: {e}", o.id))?;
        }
        objects.push(SceneObject {
            product: o.product.clone(),
            board: o.board,
            x: o.x,
            y: o.y,
            z: o.z,
            theta: o.theta,
            stack: o.stack,
            id: o.id,
            settled,
            handle: o.handle,
        });
    }
    Ok(Scene::restored(unit, objects))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::execution_scene;
    use protocol::{ShelfGeometry, ShelfLocation};
    use robot_agent::devices::Site;

    fn site(aisle: u16) -> Site {
        Site { store: StoreId::new("store-a").unwrap(), shelf: ShelfLocation { aisle, bay: 1, board: 2, geometry: ShelfGeometry::default() } }
    }

    fn soda() -> Product {
        protocol::product::table_ii_products().into_iter().find(|p| p.name == "soda can").unwrap()
    }

    #[test]
    fn a_saved_world_comes_back_as_it_was() {
        let world = SimWorld::new();
        let scene = world.scene_at(&site(1));
        {
            let mut scene = lock(&scene);
            scene.place(&soda(), 0, 0.1, 0.05, 0.0);
            scene.place(&soda(), 0, 0.1, 0.05, 0.0);
            let tipped = scene.place(&soda(), 0, 0.3, 0.2, 0.5).id;
            let o = scene.objects.iter_mut().find(|o| o.id == tipped).unwrap();
            o.settled = Some(Isometry3::from_parts(Translation3::new(0.3, 0.2, 0.03), UnitQuaternion::from_euler_angles(1.2, 0.0, 0.5)));
        }
        let slot = Slot { row: 1, column: 2, stack: 0, x: 0.2, y: 0.1, z: 0.0, theta: 0.0 };
        world.put(&(StoreId::new("store-b").unwrap(), 3, 1, 2), slot);
        let text = world.to_saved_json();
        let back = SimWorld::from_saved_json(&text).unwrap();
        assert_eq!(back.to_saved_json(), text, "a round trip changes nothing");
        assert_eq!(back.items_on_shelves(), 4);
        let restored = back.scene_at(&site(1));
        let mut restored = lock(&restored);
        assert_eq!(restored.objects.iter().map(|o| o.stack).collect::<Vec<_>>(), vec![0, 1, 0]);
        assert!(restored.objects[2].tilt_rad() > 1.0, "the tipped can is still tipped");
        assert_eq!(restored.pick_station, execution_scene(&ShelfGeometry::default()).pick_station);
        // New objects get ids after the restored ones.
        let next = restored.place(&soda(), 0, 0.5, 0.05, 0.0).id;
        assert!(next > 2, "{next}");
    }

    #[test]
    fn a_bad_file_is_an_error_not_a_guess() {
        assert!(matches!(SimWorld::from_saved_json("{ not json"), Err(SavedWorldError::Parse(_))));
        let other = SimWorld::new().to_saved_json().replace(FORMAT, "shelf-fleet-sim-world/99");
        assert!(matches!(SimWorld::from_saved_json(&other), Err(SavedWorldError::Format { .. })));
        let world = SimWorld::new();
        lock(&world.scene_at(&site(1))).place(&soda(), 0, 0.1, 0.05, 0.0);
        let off_unit = world.to_saved_json().replace("\"board\": 0", "\"board\": 7");
        assert!(matches!(SimWorld::from_saved_json(&off_unit), Err(SavedWorldError::Invalid(_))), "an object on a board the unit lacks");
    }

    #[test]
    fn saving_writes_only_a_changed_world_and_never_half_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sim-world.json");
        let world = SimWorld::new();
        assert!(SimWorld::load(&path).unwrap().is_none());
        let first = world.save_if_changed(&path, None).unwrap();
        let modified = std::fs::metadata(&path).unwrap().modified().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert_eq!(world.save_if_changed(&path, Some(&first)).unwrap(), first);
        assert_eq!(std::fs::metadata(&path).unwrap().modified().unwrap(), modified, "unchanged: not rewritten");
        lock(&world.scene_at(&site(2))).place(&soda(), 0, 0.1, 0.05, 0.0);
        world.save_if_changed(&path, Some(&first)).unwrap();
        let (back, _) = SimWorld::load(&path).unwrap().unwrap();
        assert_eq!(back.items_on_shelves(), 1);
        assert!(!path.with_extension("json.tmp").exists());
    }
}
