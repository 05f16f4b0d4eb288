//! Backups of the sled store: one file of checksummed frames, written
//! while the coordinator serves and restored into a new folder.
//!
//! File: [`BACKUP_MAGIC`], then frames of `u32 LE length`, `u32 LE CRC-32`
//! and a postcard [`Frame`]; the last frame is `End` with the generation and
//! the record count, so a truncated file is detected. The backup is taken
//! while no acknowledged write can happen, so it holds exactly the writes
//! acknowledged up to its generation.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::integrity::{self, Witness};
use crate::sled_store::{read_generation, SledStorage};
use crate::{Result, StorageError};

pub const BACKUP_MAGIC: &[u8] = b"shelf-fleet-backup/1\n";
/// Larger frames are refused on restore (a record is far smaller).
const MAX_FRAME: u32 = 64 << 20;

#[derive(Serialize, Deserialize)]
enum Frame {
    Record { tree: String, key: Vec<u8>, value: Vec<u8> },
    End { generation: u64, records: u64 },
}

/// What a backup or a restore holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BackupSummary {
    pub path: String,
    pub generation: u64,
    pub records: u64,
    pub bytes: u64,
}

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> StorageError + '_ {
    move |e| StorageError::Io(format!("{}: {e}", path.display()))
}

fn write_frame(out: &mut impl Write, frame: &Frame) -> std::io::Result<u64> {
    let body = postcard::to_stdvec(frame).expect("frames serialize");
    out.write_all(&(body.len() as u32).to_le_bytes())?;
    out.write_all(&crc32fast::hash(&body).to_le_bytes())?;
    out.write_all(&body)?;
    Ok(8 + body.len() as u64)
}

/// The next frame, `None` at a clean end of file.
fn read_frame(input: &mut impl Read, path: &Path) -> Result<Option<Frame>> {
    let bad = |reason: String| StorageError::Corrupt { tree: "backup", key: path.display().to_string(), reason };
    let mut head = [0u8; 8];
    match input.read_exact(&mut head) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(io_error(path)(e)),
    }
    let len = u32::from_le_bytes(head[..4].try_into().expect("4 bytes"));
    if len > MAX_FRAME {
        return Err(bad(format!("frame of {len} bytes")));
    }
    let mut body = vec![0u8; len as usize];
    input.read_exact(&mut body).map_err(|_| bad("truncated frame".into()))?;
    if crc32fast::hash(&body) != u32::from_le_bytes(head[4..].try_into().expect("4 bytes")) {
        return Err(bad("frame checksum mismatch".into()));
    }
    postcard::from_bytes(&body).map(Some).map_err(|e| bad(format!("frame: {e}")))
}

impl SledStorage {
    /// Writes a consistent backup of every tree to `dest` (a new file),
    /// while the store keeps serving reads; acknowledged writes wait only
    /// while the records are copied, not for the file to reach the disk.
    pub fn backup_to(&self, dest: &Path) -> Result<BackupSummary> {
        if dest.exists() {
            return Err(StorageError::Io(format!("{} already exists", dest.display())));
        }
        let partial = dest.with_extension("partial");
        let io = io_error(&partial);
        // The records are copied while no acknowledged write can happen (so
        // the copy is exactly the writes up to its generation), into the
        // page cache; the file is synced to disk after, while writes go on.
        let (file, summary) = self.quiesced(|generation| -> Result<(File, BackupSummary)> {
            let mut out = BufWriter::new(File::create(&partial).map_err(&io)?);
            out.write_all(BACKUP_MAGIC).map_err(&io)?;
            let mut bytes = BACKUP_MAGIC.len() as u64;
            let mut records = 0u64;
            for name in self.db().tree_names() {
                let tree_name = String::from_utf8_lossy(&name).into_owned();
                if tree_name == "__sled__default" {
                    continue;
                }
                for entry in self.db().open_tree(&name)?.iter() {
                    let (key, value) = entry?;
                    let frame = Frame::Record { tree: tree_name.clone(), key: key.to_vec(), value: value.to_vec() };
                    bytes += write_frame(&mut out, &frame).map_err(&io)?;
                    records += 1;
                }
            }
            bytes += write_frame(&mut out, &Frame::End { generation, records }).map_err(&io)?;
            let file = out.into_inner().map_err(|e| io(e.into_error()))?;
            Ok((file, BackupSummary { path: dest.display().to_string(), generation, records, bytes }))
        })?;
        file.sync_all().map_err(&io)?;
        std::fs::rename(&partial, dest).map_err(io_error(dest))?;
        if let Some(parent) = dest.parent().and_then(|p| File::open(if p.as_os_str().is_empty() { Path::new(".") } else { p }).ok()) {
            let _ = parent.sync_all();
        }
        Ok(summary)
    }
}

/// Restores `backup` into `dir`, which must be absent or empty. The next
/// open of `dir` starts on it and says it was restored.
pub fn restore(backup: &Path, dir: &Path) -> Result<BackupSummary> {
    if dir.exists() && std::fs::read_dir(dir).map_err(io_error(dir))?.next().is_some() {
        return Err(StorageError::Open { path: dir.display().to_string(), reason: "restore needs a new or empty folder".into() });
    }
    let result = restore_into(backup, dir);
    if result.is_err() {
        // Leave no half-restored store that could be started by mistake.
        let _ = std::fs::remove_dir_all(dir);
    }
    result
}

fn restore_into(backup: &Path, dir: &Path) -> Result<BackupSummary> {
    let mut input = BufReader::new(File::open(backup).map_err(io_error(backup))?);
    let mut magic = vec![0u8; BACKUP_MAGIC.len()];
    if input.read_exact(&mut magic).is_err() || magic != BACKUP_MAGIC {
        return Err(StorageError::Corrupt { tree: "backup", key: backup.display().to_string(), reason: "not a shelf-fleet backup".into() });
    }
    let db = sled::Config::new().path(dir).open()?;
    let mut records = 0u64;
    let end = loop {
        match read_frame(&mut input, backup)? {
            Some(Frame::Record { tree, key, value }) => {
                db.open_tree(tree.as_bytes())?.insert(key, value)?;
                records += 1;
            }
            Some(Frame::End { generation, records: expected }) => break (generation, expected),
            None => return Err(StorageError::Corrupt { tree: "backup", key: backup.display().to_string(), reason: "truncated: no end frame".into() }),
        }
    };
    let (generation, expected) = end;
    let trailing = read_frame(&mut input, backup)?.is_some();
    if trailing || expected != records || read_generation(&db.open_tree("meta")?)?.unwrap_or(0) != generation {
        return Err(StorageError::Corrupt {
            tree: "backup",
            key: backup.display().to_string(),
            reason: format!("{records} records for {expected} announced, or frames after the end"),
        });
    }
    db.flush()?;
    drop(db);
    Witness::open(dir).and_then(|mut w| w.reset(generation)).map_err(io_error(dir))?;
    let marker = format!("{} (generation {generation})\n", backup.display());
    std::fs::write(dir.join(integrity::RESTORED_MARKER), marker).map_err(io_error(dir))?;
    let bytes = std::fs::metadata(backup).map(|m| m.len()).unwrap_or(0);
    Ok(BackupSummary { path: dir.display().to_string(), generation, records, bytes })
}
