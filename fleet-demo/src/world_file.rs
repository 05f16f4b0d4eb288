//! The demo's simulated stores in its data folder (`sim-world.json`): read
//! at start, written every second while something changed and once more
//! when the robots have stopped. A file that cannot be read is set aside
//! (renamed `sim-world.json.rejected-<ms>`, never deleted), said so, and
//! the run starts on empty shelves.

use std::path::{Path, PathBuf};
use std::time::Duration;

use robot_sim::SimWorld;
use tokio::sync::watch;

/// The file in a data folder.
pub fn world_path(data_dir: &Path) -> PathBuf {
    data_dir.join("sim-world.json")
}

/// The world kept in `data_dir` (or an empty one), the text it was read
/// from, and whether a file was set aside.
pub fn load_world(data_dir: &Path) -> (SimWorld, Option<String>, bool) {
    let path = world_path(data_dir);
    match SimWorld::load(&path) {
        Ok(Some((world, text))) => {
            println!("simulated stores as the last run left them: {} items on the shelves ({})", world.items_on_shelves(), path.display());
            (world, Some(text), false)
        }
        Ok(None) => (SimWorld::new(), None, false),
        Err(e) => {
            let aside = path.with_extension(format!("json.rejected-{}", protocol::now_ms()));
            let moved = std::fs::rename(&path, &aside).map(|()| format!("set aside as {}", aside.display()));
            let moved = moved.unwrap_or_else(|e| format!("and could not be set aside: {e}"));
            eprintln!("warning: the saved simulated world {} cannot be read ({e}); {moved}; starting on empty shelves", path.display());
            tracing::warn!(path = %path.display(), error = %e, "saved simulated world rejected");
            (SimWorld::new(), None, true)
        }
    }
}

/// Writes `world` to the data folder each second it changed until `stop`;
/// returns the text last written (the caller saves once more when the
/// robots have stopped).
pub async fn keep_saving(world: SimWorld, data_dir: PathBuf, mut last: Option<String>, mut stop: watch::Receiver<bool>) -> Option<String> {
    let path = world_path(&data_dir);
    let mut every = tokio::time::interval(Duration::from_secs(1));
    let mut failures = 0u64;
    loop {
        tokio::select! {
            _ = stop.wait_for(|s| *s) => return last,
            _ = every.tick() => {}
        }
        let (w, p, l) = (world.clone(), path.clone(), last.clone());
        match tokio::task::spawn_blocking(move || w.save_if_changed(&p, l.as_deref())).await {
            Ok(Ok(text)) => last = Some(text),
            Ok(Err(e)) => {
                failures += 1;
                // Said once, then every hundredth time: bounded logs.
                if failures == 1 || failures.is_multiple_of(100) {
                    tracing::warn!(path = %path.display(), error = %e, failures, "cannot save the simulated world");
                }
            }
            Err(_) => return last,
        }
    }
}

/// The final save, once the robots have stopped.
pub fn save_now(world: &SimWorld, data_dir: &Path, last: Option<&str>) {
    let path = world_path(data_dir);
    if let Err(e) = world.save_if_changed(&path, last) {
        eprintln!("warning: cannot save the simulated world to {}: {e}", path.display());
    }
}
