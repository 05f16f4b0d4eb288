//! A damaged or rolled-back data folder must refuse to open, naming the
//! folder and what to do; `verify` must name the damage; a backup taken
//! while writing restores every acknowledged job.

use std::path::Path;

use protocol::*;
use skill_store::{backup, verify, OpenOptions, OpenVerdict, SledStorage, Storage, StorageError};

fn job(n: u32) -> JobRecord {
    JobRecord::queued(
        RestockJob {
            id: JobId::new(format!("job-{n:03}")).unwrap(),
            store: StoreId::new("store-a").unwrap(),
            shelf: ShelfLocation { aisle: 1, bay: 2, board: 3, geometry: ShelfGeometry::default() },
            program: ProgramRef { id: ProgramId::new("cans").unwrap(), version: 1 },
            quantity: Quantity::Fill,
            priority: 5,
            created_ms: 10,
            not_before_ms: None,
            deadline_ms: None,
        },
        10,
    )
}

/// A store with `jobs` jobs, each written `writes` times (as a job moves
/// from queued to completed), closed cleanly.
fn store_with_jobs(dir: &Path, jobs: u32, writes: u32) {
    let store = SledStorage::open(dir).unwrap();
    for round in 0..writes {
        for n in 0..jobs {
            let mut record = job(n);
            record.job.priority = round as u8;
            store.put_job(&record).unwrap();
        }
    }
    store.flush().unwrap();
}

/// sled preallocates its file: the damage goes into what it wrote.
fn used_len(bytes: &[u8]) -> usize {
    bytes.iter().rposition(|b| *b != 0).map_or(0, |i| i + 1)
}

fn flip_middle(path: &Path, count: usize) {
    let mut bytes = std::fs::read(path).unwrap();
    let start = used_len(&bytes) / 2;
    for b in &mut bytes[start..start + count] {
        *b = !*b;
    }
    std::fs::write(path, bytes).unwrap();
}

fn truncate_to_half(path: &Path) {
    let used = used_len(&std::fs::read(path).unwrap()) as u64;
    std::fs::OpenOptions::new().write(true).open(path).unwrap().set_len(used / 2).unwrap();
}

fn delete_snapshots(dir: &Path) -> usize {
    let mut deleted = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let entry = entry.unwrap();
        if entry.file_name().to_string_lossy().starts_with("snap.") {
            std::fs::remove_file(entry.path()).unwrap();
            deleted += 1;
        }
    }
    deleted
}

/// The refusal names the folder and the way out.
fn assert_refused(dir: &Path) -> String {
    let err = SledStorage::open(dir).err().expect("a damaged store opened as if healthy");
    let text = err.to_string();
    assert!(matches!(err, StorageError::Damaged { .. }), "{text}");
    assert!(text.contains(&dir.display().to_string()), "names the folder: {text}");
    assert!(text.contains("store restore") && text.contains("--accept-rollback"), "says what to do: {text}");
    text
}

#[test]
fn sixty_four_flipped_bytes_in_the_middle_of_the_database_refuse_to_open() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 10, 1);
    flip_middle(&dir.path().join("db"), 64);
    assert_refused(dir.path());
    let report = verify::verify(dir.path());
    assert!(report.map(|r| !r.is_sound()).unwrap_or(true), "verify calls it sound");
}

#[test]
fn a_database_truncated_to_half_refuses_to_open() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 10, 1);
    truncate_to_half(&dir.path().join("db"));
    let text = assert_refused(dir.path());
    assert!(text.contains("acknowledged"), "{text}");
    let report = verify::verify(dir.path()).unwrap();
    assert!(report.problems.iter().any(|p| p.contains("older than the acknowledged")), "{:?}", report.problems);
}

#[test]
fn a_deleted_snapshot_and_a_truncated_database_refuse_to_open() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 30, 3);
    delete_snapshots(dir.path());
    truncate_to_half(&dir.path().join("db"));
    assert_refused(dir.path());
}

#[test]
fn accepting_the_rollback_starts_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 10, 1);
    truncate_to_half(&dir.path().join("db"));
    let store = SledStorage::open_with(dir.path(), OpenOptions { accept_rollback: true, ..OpenOptions::default() }).unwrap();
    assert!(matches!(store.verdict(), OpenVerdict::RolledBack { acknowledged: Some(10), .. }), "{}", store.verdict());
    store.put_job(&job(99)).unwrap();
    drop(store);
    // Accepted once: the witness now follows the store.
    let store = SledStorage::open(dir.path()).unwrap();
    assert!(matches!(store.verdict(), OpenVerdict::Consistent { .. }), "{}", store.verdict());
}

#[test]
fn a_flipped_record_is_named_by_verify_and_refused() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 3, 1);
    // Change one byte inside a record's body where sled still reads it:
    // rewrite the value with the checksum of the original.
    {
        let db = sled::open(dir.path()).unwrap();
        let jobs = db.open_tree("jobs").unwrap();
        let mut value = jobs.get("job-001").unwrap().unwrap().to_vec();
        let last = value.len() - 1;
        value[last] ^= 0x01;
        jobs.insert("job-001", value).unwrap();
        db.flush().unwrap();
    }
    let text = assert_refused(dir.path());
    assert!(text.contains("jobs/job-001"), "{text}");
    let report = verify::verify(dir.path()).unwrap();
    assert_eq!(report.records.damaged_count, 1);
    assert!(report.records.damaged[0].starts_with("jobs/job-001: checksum mismatch"), "{:?}", report.records.damaged);
}

#[test]
fn a_missing_witness_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 3, 1);
    std::fs::remove_file(dir.path().join(skill_store::integrity::WITNESS_FILE)).unwrap();
    let text = assert_refused(dir.path());
    assert!(text.contains("witness"), "{text}");
}

#[test]
fn a_sound_store_verifies_and_reopens_consistent() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 5, 2);
    let report = verify::verify(dir.path()).unwrap();
    assert!(report.is_sound(), "{:?}", report.problems);
    assert_eq!(report.generation, Some(10));
    assert_eq!(report.acknowledged, Some(10));
    assert!(report.records.trees.contains(&("jobs".to_string(), 5)), "{:?}", report.records.trees);
    let store = SledStorage::open(dir.path()).unwrap();
    assert_eq!(store.verdict(), &OpenVerdict::Consistent { generation: 10 });
    assert_eq!(store.generation(), 10);
}

#[test]
fn a_backup_taken_while_writing_restores_every_acknowledged_job() {
    let dir = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let store = std::sync::Arc::new(SledStorage::open(dir.path()).unwrap());
    let writer = {
        let store = store.clone();
        std::thread::spawn(move || {
            for n in 0..200 {
                store.put_job(&job(n)).unwrap();
            }
        })
    };
    std::thread::sleep(std::time::Duration::from_millis(20));
    let file = out.path().join("fleet.backup");
    let summary = store.backup(&file).unwrap();
    writer.join().unwrap();
    assert!(summary.generation > 0);

    let restored = out.path().join("restored");
    let restore = backup::restore(&file, &restored).unwrap();
    assert_eq!(restore.generation, summary.generation);
    let back = SledStorage::open(&restored).unwrap();
    assert!(matches!(back.verdict(), OpenVerdict::Restored { .. }), "{}", back.verdict());
    // Exactly the jobs acknowledged before the backup: one per generation.
    let jobs = back.jobs().unwrap();
    assert_eq!(jobs.len() as u64, summary.generation);
    assert!(jobs.iter().zip(0..).all(|(j, n)| j.job.id.as_str() == format!("job-{n:03}")));
    drop(back);
    let again = SledStorage::open(&restored).unwrap();
    assert!(matches!(again.verdict(), OpenVerdict::Consistent { .. }), "says restored once: {}", again.verdict());
}

#[test]
fn a_damaged_backup_is_refused_and_leaves_no_store() {
    let dir = tempfile::tempdir().unwrap();
    store_with_jobs(dir.path(), 20, 1);
    let store = SledStorage::open(dir.path()).unwrap();
    let file = dir.path().join("b.backup");
    store.backup(&file).unwrap();
    let mut bytes = std::fs::read(&file).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    let bad = dir.path().join("bad.backup");
    std::fs::write(&bad, &bytes).unwrap();
    let target = dir.path().join("target");
    assert!(backup::restore(&bad, &target).is_err());
    assert!(!target.exists());
    std::fs::write(&bad, &bytes[..mid]).unwrap();
    assert!(backup::restore(&bad, &target).is_err());
    assert!(backup::restore(&file, dir.path()).is_err(), "restores only into an empty folder");
}

/// Copies the folder `from` to `to` (files only, as a backup tool would).
fn copy_folder(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_folder(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// An older copy of the whole data folder put back is consistent with the
/// witness inside it; the second witness, outside the folder, catches it,
/// names both, and an accepted rollback starts again from the copy.
#[test]
fn an_older_copy_of_the_whole_folder_is_caught_by_the_second_witness() {
    let root = tempfile::tempdir().unwrap();
    let (data, witness, old) = (root.path().join("data"), root.path().join("witness-disk"), root.path().join("copy"));
    let with_witness = || OpenOptions { witness_dir: Some(witness.clone()), ..OpenOptions::default() };
    {
        let store = SledStorage::open_with(&data, with_witness()).unwrap();
        for n in 0..3 {
            store.put_job(&job(n)).unwrap();
        }
    }
    copy_folder(&data, &old);
    {
        let store = SledStorage::open_with(&data, with_witness()).unwrap();
        for n in 3..5 {
            store.put_job(&job(n)).unwrap();
        }
    }
    std::fs::remove_dir_all(&data).unwrap();
    copy_folder(&old, &data);
    // Its own witness agrees with it: without the second one it opens.
    assert!(matches!(SledStorage::open(&data).unwrap().verdict(), OpenVerdict::Consistent { generation: 3 }));
    match SledStorage::open_with(&data, with_witness()) {
        Err(StorageError::Damaged { reason, .. }) => {
            assert!(reason.contains("older than the 5 its second witness") && reason.contains("witness-disk"), "{reason}");
        }
        Err(other) => panic!("{other}"),
        Ok(store) => panic!("opened: {:?}", store.verdict()),
    }
    // The folder replaced by an empty one is caught too.
    let empty = root.path().join("empty");
    let refused = SledStorage::open_with(&empty, with_witness());
    assert!(matches!(refused, Err(StorageError::Damaged { .. })), "a new store with a witness that saw generation 5");
    // Accepted, the copy is the store again and the second witness follows it.
    let store = SledStorage::open_with(&data, OpenOptions { accept_rollback: true, ..with_witness() }).unwrap();
    assert_eq!((store.jobs().unwrap().len(), store.generation()), (3, 3));
    drop(store);
    assert!(matches!(SledStorage::open_with(&data, with_witness()).unwrap().verdict(), OpenVerdict::Consistent { generation: 3 }));
}
