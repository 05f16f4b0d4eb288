//! A shortcut robot whose world is a file several agent processes share:
//! the chaos and fencing tests run each agent as its own process (to stop,
//! kill and cut them off), and still need one simulated world to count
//! every item in. Each pick-and-place locks the file, checks the slot,
//! records the item and who placed it, and unlocks; a placement on an
//! occupied slot (two robots on one shelf: a collision in a real store) is
//! recorded as a conflict, not silently dropped.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use protocol::{Quantity, RestockJob, ShelfProgram, Slot};
use serde::{Deserialize, Serialize};

use robot_agent::executor::{Check, ExecError, JobExecutor, Step};

/// One placed item, or one refused for a taken slot.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Placement {
    pub robot: String,
    pub job: String,
    pub shelf: String,
    pub slot: (u8, u8, u8),
}

/// The file's contents.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SharedWorld {
    /// Occupied slots by shelf (`store/aisle/bay/board`).
    pub shelves: BTreeMap<String, Vec<(u8, u8, u8)>>,
    pub placements: Vec<Placement>,
    pub conflicts: Vec<Placement>,
}

impl SharedWorld {
    /// Reads the world in `path` (empty when the file is new).
    pub fn read(path: &Path) -> std::io::Result<Self> {
        let file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(path)?;
        file.lock_shared()?;
        load(&file)
    }

    pub fn items(&self) -> usize {
        self.shelves.values().map(Vec::len).sum()
    }
}

fn load(mut file: &File) -> std::io::Result<SharedWorld> {
    let mut text = String::new();
    file.seek(SeekFrom::Start(0))?;
    file.read_to_string(&mut text)?;
    if text.trim().is_empty() {
        return Ok(SharedWorld::default());
    }
    serde_json::from_str(&text).map_err(std::io::Error::other)
}

/// The shortcut robot of [`super::ShortcutRobot`], on a shared file.
pub struct SharedWorldRobot {
    path: PathBuf,
    robot: String,
    time_per_item: Duration,
}

impl SharedWorldRobot {
    pub fn new(path: impl Into<PathBuf>, robot: impl Into<String>, time_per_item: Duration) -> Self {
        SharedWorldRobot { path: path.into(), robot: robot.into(), time_per_item }
    }

    /// Runs `f` on the world with the file locked for writing.
    fn update<T>(&self, f: impl FnOnce(&mut SharedWorld) -> T) -> Result<T, ExecError> {
        let fail = |e: std::io::Error| ExecError::Device(format!("shared world {}: {e}", self.path.display()));
        let mut file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&self.path).map_err(fail)?;
        file.lock().map_err(fail)?;
        let mut world = load(&file).map_err(fail)?;
        let out = f(&mut world);
        let text = serde_json::to_string(&world).expect("the world serializes");
        file.set_len(0).map_err(fail)?;
        file.seek(SeekFrom::Start(0)).map_err(fail)?;
        file.write_all(text.as_bytes()).map_err(fail)?;
        file.sync_data().map_err(fail)?;
        Ok(out)
    }
}

fn shelf_of(job: &RestockJob) -> String {
    format!("{}/{}/{}/{}", job.store, job.shelf.aisle, job.shelf.bay, job.shelf.board)
}

impl JobExecutor for SharedWorldRobot {
    /// "Perceives" the shelf: only empty slots are planned, in fill order.
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        let slots = program.goal.slots(&program.product, &job.shelf.geometry).map_err(|e| ExecError::Layout(e.to_string()))?;
        let world = SharedWorld::read(&self.path).map_err(|e| ExecError::Device(format!("shared world {}: {e}", self.path.display())))?;
        let taken = world.shelves.get(&shelf_of(job)).cloned().unwrap_or_default();
        let empty = slots.into_iter().filter(|s| !taken.contains(&(s.row, s.column, s.stack)));
        Ok(match job.quantity {
            Quantity::Fill | Quantity::Audit => empty.collect(),
            Quantity::Items(n) => empty.take(usize::from(n)).collect(),
        })
    }

    /// Puts an item at `todo[0]` in the shared file, unless another robot's
    /// placement is there (a conflict, recorded), then takes the time per
    /// item. The check and the
    /// write are one update of the file, right after the runtime's fencing
    /// check: the time an arm takes comes after, as the old runtime paced
    /// it (a wait between the check and the write let a robot that had
    /// lost its job write into a slot its successor had filled).
    fn place_next(&mut self, job: &RestockJob, _program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError> {
        let Some(slot) = todo.first().copied() else { return Err(ExecError::Layout("nothing left to place".into())) };
        let shelf = shelf_of(job);
        let at = (slot.row, slot.column, slot.stack);
        let placement = Placement { robot: self.robot.clone(), job: job.id.to_string(), shelf: shelf.clone(), slot: at };
        let placed = self.update(|world| {
            let taken = world.shelves.entry(shelf).or_default();
            if taken.contains(&at) {
                // Another robot worked this shelf while this one held the
                // job: what the chaos tests look for.
                world.conflicts.push(placement);
                return false;
            }
            taken.push(at);
            world.placements.push(placement);
            true
        })?;
        if !placed {
            return Ok(Step::FilledMeanwhile { slot });
        }
        std::thread::sleep(self.time_per_item);
        Ok(Step::Placed { slot, action: "shortcut".into(), check: Check::OnSlot })
    }
}
