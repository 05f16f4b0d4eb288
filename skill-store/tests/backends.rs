//! The same behaviour tests run against both backends.

use protocol::*;
use skill_store::{MemoryStorage, SledStorage, Storage, StorageError};

fn program(id: &str, version: u32) -> ShelfProgram {
    ShelfProgram {
        id: ProgramId::new(id).unwrap(),
        version,
        product: Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap(),
        goal: Arrangement { columns: version as u8 % 7 + 1, ..Arrangement::default() },
        actions: vec![],
        provenance: Provenance {
            robot: RobotId::new("fetch-1").unwrap(),
            store: StoreId::new("store-a").unwrap(),
            taught_at_ms: 1,
            parent_version: version.checked_sub(1).filter(|v| *v > 0),
        },
    }
}

fn job(n: u32) -> JobRecord {
    JobRecord::queued(
        RestockJob {
            id: JobId::new(format!("job-{n}")).unwrap(),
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

fn every_version_is_kept(store: &dyn Storage) {
    for v in 1..=3 {
        store.put_program(&program("cans", v)).unwrap();
    }
    store.put_program(&program("boxes", 1)).unwrap();
    let id = ProgramId::new("cans").unwrap();
    assert_eq!(store.program_versions(&id).unwrap().iter().map(|p| p.version).collect::<Vec<_>>(), vec![1, 2, 3]);
    assert_eq!(store.latest_program(&id).unwrap().unwrap().version, 3);
    assert_eq!(store.program(&id, 2).unwrap().unwrap(), program("cans", 2));
    assert!(store.program(&id, 4).unwrap().is_none());
    let latest = store.latest_programs().unwrap();
    assert_eq!(latest.iter().map(|p| (p.id.as_str().to_string(), p.version)).collect::<Vec<_>>(), vec![("boxes".into(), 1), ("cans".into(), 3)]);
}

fn versions_are_never_overwritten_or_skipped(store: &dyn Storage) {
    store.put_program(&program("cans", 1)).unwrap();
    assert!(matches!(store.put_program(&program("cans", 1)), Err(StorageError::VersionExists { .. })));
    assert!(matches!(store.put_program(&program("cans", 3)), Err(StorageError::VersionGap { expected: 2, .. })));
    assert!(matches!(store.put_program(&program("other", 2)), Err(StorageError::VersionGap { expected: 1, .. })));
    let mut bad = program("cans", 2);
    bad.goal.columns = 0;
    assert!(matches!(store.put_program(&bad), Err(StorageError::Invalid(_))));
    assert_eq!(store.program_versions(&ProgramId::new("cans").unwrap()).unwrap().len(), 1);
}

fn jobs_keep_their_history(store: &dyn Storage) {
    let mut record = job(1);
    store.put_job(&record).unwrap();
    record.transition(JobState::Assigned { robot: RobotId::new("fetch-1").unwrap(), attempt: 1 }, 20);
    store.put_job(&record).unwrap();
    store.put_job(&job(2)).unwrap();
    let back = store.job(&JobId::new("job-1").unwrap()).unwrap().unwrap();
    assert_eq!(back.history.len(), 2);
    assert_eq!(back, record);
    assert_eq!(store.jobs().unwrap().len(), 2);
    assert!(store.job(&JobId::new("job-9").unwrap()).unwrap().is_none());
    let a = store.next_job_number().unwrap();
    let b = store.next_job_number().unwrap();
    assert!(b > a);
}

fn robots_are_recorded(store: &dyn Storage) {
    let state = RobotState {
        robot: RobotId::new("fetch-1").unwrap(),
        store: StoreId::new("store-a").unwrap(),
        status: RobotStatus::Idle,
        battery: 0.9,
        current_job: None,
        progress: Progress::default(),
        seq: 1,
        at_ms: 5,
        aisle: 2,
        capabilities: Capabilities::fetch(),
    };
    store.put_robot(&state).unwrap();
    assert_eq!(store.robot(&state.robot).unwrap().unwrap(), state);
    assert_eq!(store.robots().unwrap(), vec![state]);
}

macro_rules! shared_tests {
    ($($name:ident),*) => {
        mod memory {
            $(#[test] fn $name() { super::$name(&skill_store::MemoryStorage::new()); })*
        }
        mod sled_backend {
            $(#[test] fn $name() {
                let dir = tempfile::tempdir().unwrap();
                super::$name(&skill_store::SledStorage::open(dir.path()).unwrap());
            })*
        }
    };
}

shared_tests!(every_version_is_kept, versions_are_never_overwritten_or_skipped, jobs_keep_their_history, robots_are_recorded);

#[test]
fn sled_store_survives_reopen() {
    let dir = tempfile::tempdir().unwrap();
    {
        let store = SledStorage::open(dir.path()).unwrap();
        store.put_program(&program("cans", 1)).unwrap();
        store.put_job(&job(1)).unwrap();
    }
    let store = SledStorage::open(dir.path()).unwrap();
    assert_eq!(store.latest_programs().unwrap().len(), 1);
    assert_eq!(store.jobs().unwrap().len(), 1);
    let n = store.next_job_number().unwrap();
    drop(store);
    let store = SledStorage::open(dir.path()).unwrap();
    assert!(store.next_job_number().unwrap() > n, "job numbers repeat after reopen");
}

#[test]
fn foreign_sled_database_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    {
        let db = sled::open(dir.path()).unwrap();
        db.insert("someone", "else").unwrap();
        db.flush().unwrap();
    }
    let err = SledStorage::open(dir.path()).err().expect("foreign database accepted");
    assert!(matches!(err, StorageError::Foreign { .. }), "{err}");
    // Nothing was changed: the foreign data is still there.
    let db = sled::open(dir.path()).unwrap();
    assert_eq!(db.get("someone").unwrap().unwrap().as_ref(), b"else");
}

#[test]
fn corrupt_database_files_give_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    {
        let store = SledStorage::open(dir.path()).unwrap();
        store.put_program(&program("cans", 1)).unwrap();
    }
    std::fs::write(dir.path().join("conf"), b"\xff\xfe garbage").unwrap();
    let err = SledStorage::open(dir.path()).err().expect("corrupt database accepted");
    assert!(matches!(err, StorageError::Open { .. }), "{err}");
}

#[test]
fn a_file_instead_of_a_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("data");
    std::fs::write(&file, b"x").unwrap();
    assert!(matches!(SledStorage::open(&file), Err(StorageError::Open { .. })));
}

#[test]
fn memory_store_is_a_store() {
    let store: Box<dyn Storage> = Box::new(MemoryStorage::new());
    assert!(store.jobs().unwrap().is_empty());
}
