//! Integrity of the sled store: a checksum on every record, and a
//! generation number that proves the store is not older than what the
//! coordinator acknowledged.
//!
//! Why both: sled recovers the longest intact prefix of its log, so a
//! flipped block or a truncated file opens as a healthy but *older* store,
//! with no error. The generation is bumped in the same sled transaction as
//! every acknowledged write, and after the flush it is also written, and
//! fsynced, to a small witness file beside the database. A store whose
//! generation is below its witness lost acknowledged writes. Checksums
//! catch bytes that changed inside records sled still returns.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The witness file, in the store's folder.
pub const WITNESS_FILE: &str = "generation.witness";
/// Written by `restore`; the next open says it started from a backup.
pub const RESTORED_MARKER: &str = "restored-from";

/// Record versions: 1 (legacy, no checksum) and 2 (CRC-32 of the body).
pub(crate) const LEGACY_RECORD: u8 = 1;
pub(crate) const SEALED_RECORD: u8 = 2;

/// Prefixes `body` with the sealed record version and its CRC-32.
pub(crate) fn seal(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 5);
    out.push(SEALED_RECORD);
    out.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
    out.extend_from_slice(body);
    out
}

/// The body of a stored record, or why it cannot be trusted.
pub(crate) fn unseal(value: &[u8]) -> Result<&[u8], String> {
    match value.split_first() {
        Some((&SEALED_RECORD, rest)) if rest.len() >= 4 => {
            let (sum, body) = rest.split_at(4);
            let stored = u32::from_le_bytes(sum.try_into().expect("4 bytes"));
            let actual = crc32fast::hash(body);
            if stored == actual {
                Ok(body)
            } else {
                Err(format!("checksum mismatch (stored {stored:08x}, computed {actual:08x})"))
            }
        }
        Some((&SEALED_RECORD, _)) => Err("record shorter than its checksum".into()),
        Some((&LEGACY_RECORD, body)) => Ok(body),
        Some((other, _)) => Err(format!("unknown record version {other}")),
        None => Err("empty record".into()),
    }
}

const SLOT: usize = 16;
const MAGIC: &[u8; 4] = b"SFGW";

/// The fsynced copy of the last acknowledged generation. Two checksummed
/// slots written alternately, so a torn write leaves the previous value.
pub(crate) struct Witness {
    file: File,
    path: PathBuf,
}

impl Witness {
    /// Opens (creating) the witness in `dir`.
    pub(crate) fn open(dir: &Path) -> std::io::Result<Self> {
        let path = dir.join(WITNESS_FILE);
        let file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path)?;
        Ok(Witness { file, path })
    }

    /// The last generation written: `Ok(None)` for a missing or empty file,
    /// an error when the file exists but neither slot is intact.
    pub(crate) fn read_in(dir: &Path) -> Result<Option<u64>, String> {
        let path = dir.join(WITNESS_FILE);
        let mut bytes = Vec::new();
        match File::open(&path) {
            Ok(mut f) => f.read_to_end(&mut bytes).map_err(|e| format!("cannot read {}: {e}", path.display()))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("cannot read {}: {e}", path.display())),
        };
        if bytes.is_empty() {
            return Ok(None);
        }
        bytes.chunks(SLOT).filter_map(decode_slot).max().map(Some).ok_or_else(|| format!("{} is damaged (no intact slot)", path.display()))
    }

    /// Writes `generation` durably (fdatasync) before returning.
    pub(crate) fn write(&mut self, generation: u64) -> std::io::Result<()> {
        self.file.seek(SeekFrom::Start((generation % 2) * SLOT as u64))?;
        self.file.write_all(&encode_slot(generation))?;
        self.file.sync_data()
    }

    /// Writes `generation` to both slots (adopting a store's generation).
    pub(crate) fn reset(&mut self, generation: u64) -> std::io::Result<()> {
        self.file.set_len(0)?;
        self.file.seek(SeekFrom::Start(0))?;
        let slot = encode_slot(generation);
        self.file.write_all(&slot)?;
        self.file.write_all(&slot)?;
        self.file.sync_all()?;
        if let Some(dir) = self.path.parent() {
            // The file's directory entry must be durable too.
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }
}

fn encode_slot(generation: u64) -> [u8; SLOT] {
    let mut slot = [0u8; SLOT];
    slot[..4].copy_from_slice(MAGIC);
    slot[4..12].copy_from_slice(&generation.to_le_bytes());
    let sum = crc32fast::hash(&slot[..12]);
    slot[12..].copy_from_slice(&sum.to_le_bytes());
    slot
}

fn decode_slot(slot: &[u8]) -> Option<u64> {
    if slot.len() != SLOT || &slot[..4] != MAGIC {
        return None;
    }
    let sum = u32::from_le_bytes(slot[12..].try_into().ok()?);
    (crc32fast::hash(&slot[..12]) == sum).then(|| u64::from_le_bytes(slot[4..12].try_into().expect("8 bytes")))
}

/// What is wrong with a store at generation `stored` whose witness in
/// `dir` read as `acknowledged`, if anything: the one rule both opening
/// and `store verify` apply.
pub(crate) fn generation_problem(stored: Option<u64>, acknowledged: &Result<Option<u64>, String>, dir: &Path) -> Option<String> {
    let witness = dir.join(WITNESS_FILE);
    match acknowledged {
        Err(e) => Some(e.clone()),
        Ok(Some(ack)) if stored.unwrap_or(0) < *ack => Some(format!(
            "generation {} is older than the acknowledged {ack} (see {}): acknowledged writes are missing",
            stored.unwrap_or(0),
            witness.display()
        )),
        Ok(None) if stored.is_some_and(|g| g > 0) => {
            Some(format!("its generation witness {} is missing (a copy of the store without it, or a damaged folder)", witness.display()))
        }
        Ok(_) => None,
    }
}

/// How a store compared with its witness when it was opened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OpenVerdict {
    /// A new, empty store.
    Fresh,
    /// The store holds every acknowledged write.
    Consistent { generation: u64 },
    /// A store written before generations existed; its witness starts now.
    Adopted { generation: u64 },
    /// Older than acknowledged or damaged, and accepted (`--accept-rollback`).
    RolledBack { store: u64, acknowledged: Option<u64>, skipped_records: u64 },
    /// Restored from a backup: older by intent.
    Restored { from: String, generation: u64 },
}

impl std::fmt::Display for OpenVerdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OpenVerdict::Fresh => write!(f, "new store"),
            OpenVerdict::Consistent { generation } => write!(f, "consistent at generation {generation}"),
            OpenVerdict::Adopted { generation } => write!(f, "store without a generation witness adopted at generation {generation}"),
            OpenVerdict::RolledBack { store, acknowledged, skipped_records } => write!(
                f,
                "ROLLED BACK by --accept-rollback: store at generation {store}, acknowledged {}, {skipped_records} damaged records skipped; jobs acknowledged since may be lost or run again",
                acknowledged.map_or("unknown".to_string(), |g| g.to_string())
            ),
            OpenVerdict::Restored { from, generation } => write!(f, "started from a restored backup ({from}) at generation {generation}"),
        }
    }
}

/// What to do about a damaged store, for error messages.
pub const DAMAGE_ADVICE: &str = "nothing was changed. Restore the latest backup with `coordinator store restore BACKUP DIR`, or, to run on what is left, start with --accept-rollback (jobs acknowledged since may be lost or run again)";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_record_round_trips_and_any_flipped_bit_is_caught() {
        let body = b"a job record".to_vec();
        let sealed = seal(&body);
        assert_eq!(unseal(&sealed).unwrap(), &body[..]);
        for i in 1..sealed.len() {
            let mut bad = sealed.clone();
            bad[i] ^= 0x10;
            assert!(unseal(&bad).is_err(), "byte {i}");
        }
        assert_eq!(unseal(b"\x01legacy").unwrap(), b"legacy");
        assert!(unseal(b"\x09x").is_err());
        assert!(unseal(b"").is_err());
    }

    #[test]
    fn the_witness_keeps_the_newest_intact_slot() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(Witness::read_in(dir.path()).unwrap(), None);
        let mut w = Witness::open(dir.path()).unwrap();
        for g in 1..=5 {
            w.write(g).unwrap();
        }
        assert_eq!(Witness::read_in(dir.path()).unwrap(), Some(5));
        // A torn write of generation 6 (slot 0) leaves 5.
        let path = dir.path().join(WITNESS_FILE);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[5] ^= 0xff;
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(Witness::read_in(dir.path()).unwrap(), Some(5));
        std::fs::write(&path, [0u8; 32]).unwrap();
        assert!(Witness::read_in(dir.path()).is_err());
        w.reset(9).unwrap();
        assert_eq!(Witness::read_in(dir.path()).unwrap(), Some(9));
    }
}
