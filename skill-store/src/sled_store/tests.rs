use super::*;

#[test]
fn corrupt_records_are_skipped_counted_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let store = SledStorage::open(dir.path()).unwrap();
    store.put_raw_job("job-bad", b"\x01\xff\xff\xff");
    store.put_raw_job("job-old", b"\x07abc");
    assert!(store.jobs().unwrap().is_empty());
    assert_eq!(store.corrupt_records(), 2);
    let err = store.job(&JobId::new("job-bad").unwrap()).unwrap_err();
    assert!(matches!(err, StorageError::Corrupt { tree: "jobs", .. }), "{err}");
}

#[test]
fn a_group_commit_write_is_durable_only_once_synced_and_one_flush_covers_many() {
    let dir = tempfile::tempdir().unwrap();
    let store = SledStorage::open(dir.path()).unwrap();
    let deferred = store.group_commit();
    let layout = |name: &str| protocol::StoreLayout::uniform(protocol::StoreId::new(name).unwrap(), 1, 1, 1, protocol::ShelfGeometry::default());
    let start = store.generation();
    for name in ["store-a", "store-b", "store-c"] {
        deferred.put_layout(&layout(name)).unwrap();
    }
    // Applied (both handles see the records and the generation), not
    // yet acknowledged: the witness still says the start.
    assert_eq!((store.generation(), deferred.durable_generation()), (start + 3, start));
    assert_eq!(store.layouts().unwrap().len(), 3);
    assert_eq!(Witness::read_in(dir.path()).unwrap(), Some(start));
    assert_eq!(deferred.sync().unwrap(), start + 3);
    assert_eq!((store.durable_generation(), Witness::read_in(dir.path()).unwrap()), (start + 3, Some(start + 3)));
    // A plain handle's write is durable when it returns, and carries the
    // deferred writes before it with it.
    deferred.put_layout(&layout("store-d")).unwrap();
    store.put_layout(&layout("store-e")).unwrap();
    assert_eq!((store.durable_generation(), Witness::read_in(dir.path()).unwrap()), (start + 5, Some(start + 5)));
    drop((store, deferred));
    let reopened = SledStorage::open(dir.path()).unwrap();
    assert_eq!((reopened.generation(), reopened.layouts().unwrap().len()), (start + 5, 5));
}
