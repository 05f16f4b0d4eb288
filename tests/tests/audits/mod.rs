//! The audit loop over real Zenoh sessions: a robot restocks a shelf,
//! shoppers take items, a scan sends a robot to look (no arm motion), the
//! coordinator finds the shelf low and queues a fill job, which a robot
//! completes.

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::*;
use robot_sim::SimWorld;

use crate::support::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scan_finds_a_depleted_shelf_and_a_robot_restocks_it() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, std::time::Duration::from_millis(5), &world);
    let op = operator(&coordinator.endpoints).await;
    let program = boxes_program();
    assert!(matches!(call(&op, Request::UploadProgram(program.clone())).await.unwrap(), Reply::ProgramStored(_)));
    let fill = spec("store-a", &program, Quantity::Fill, 1);
    let location = fill.shelf.clone();
    let first = submit(&op, fill).await;
    let done = wait_all_ended(&op, std::slice::from_ref(&first), 60).await;
    assert!(matches!(done[0].state, JobState::Completed { .. }), "{:?}", done[0].state);
    let id = ShelfId { store: StoreId::new("store-a").unwrap(), aisle: location.aisle, bay: location.bay, board: location.board };
    let shelf = match call(&op, Request::GetShelf(id.clone())).await.unwrap() {
        Reply::Shelf(shelf) => shelf,
        other => panic!("{other:?}"),
    };
    assert_eq!((shelf.fill_ratio, shelf.filled.len()), (1.0, usize::from(shelf.slots)));
    // Shoppers take two of the three boxes.
    let key = (id.store.clone(), id.aisle, id.bay, id.board);
    assert_eq!(world.take(&key, (0, 0, 0)) + world.take(&key, (0, 2, 0)), 2);
    let query = ShelfQuery { store: Some(id.store.clone()), aisle: Some(id.aisle), limit: 10, ..Default::default() };
    let Reply::Queued(audits) = call(&op, Request::Scan(query)).await.unwrap() else { panic!("scan refused") };
    assert_eq!(audits.len(), 1);
    let audited = wait_all_ended(&op, &audits, 60).await;
    assert!(matches!(audited[0].state, JobState::Completed { .. }), "{:?}", audited[0].state);
    assert_eq!(audited[0].progress.placed, 0, "an audit places nothing");
    // The fill job the audit caused runs to completion.
    let restock = within(20, "the audit's restocking job", async {
        loop {
            let page = match call(&op, Request::ListJobs(JobQuery { aisle: Some(id.aisle), ..JobQuery::page(0, 100) })).await.unwrap() {
                Reply::Jobs(page) => page,
                other => panic!("{other:?}"),
            };
            if let Some(r) = page.jobs.iter().find(|r| r.job.id != first && r.job.quantity == Quantity::Fill) {
                return r.job.id.clone();
            }
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        }
    })
    .await;
    let restocked = wait_all_ended(&op, std::slice::from_ref(&restock), 60).await;
    assert!(matches!(restocked[0].state, JobState::Completed { .. }), "{:?}", restocked[0].state);
    assert_eq!(restocked[0].progress.placed, 2, "only the two taken boxes are put back");
    let shelf = match call(&op, Request::GetShelf(id)).await.unwrap() {
        Reply::Shelf(shelf) => shelf,
        other => panic!("{other:?}"),
    };
    assert_eq!((shelf.fill_ratio, shelf.active_job.clone()), (1.0, None));
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
