//! The store's side of the demo loop: shoppers emptying shelves at a set
//! rate, and the store manager's audit round that sends robots to look.

use std::time::Duration;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::{ShelfPage, ShelfQuery, StoreId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot_sim::SimWorld;
use tokio::sync::watch;

/// Of the shoppers who touch an item, those who put it back turned round.
const TURNED_BACK_SHARE: f64 = 0.15;

/// Shoppers in every one of `stores`: each store loses one item every
/// `60 / per_minute` seconds (from the front of a random column of its
/// shelves; one shopper in seven puts it back turned round instead) until
/// `stop`. A shelf a robot is restocking is out of their
/// reach (the robot stands in front of it). Reproducible from `seed`.
pub async fn shop(world: SimWorld, operator: zenoh::Session, stores: Vec<StoreId>, per_minute: f64, seed: u64, mut stop: watch::Receiver<bool>) {
    if per_minute <= 0.0 || stores.is_empty() {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(60.0 / per_minute));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await; // the first tick is immediate: the shelves are bare
    loop {
        tokio::select! {
            _ = stop.wait_for(|s| *s) => return,
            _ = tick.tick() => {}
        }
        for store in &stores {
            let busy = shelves_being_restocked(&operator, store).await;
            let open = |k: &robot_sim::world::ShelfKey| !busy.contains(&(k.1, k.2, k.3));
            // Some shoppers look at an item and put it back the wrong way
            // round: the next audit finds its label turned away.
            if rng.random_bool(TURNED_BACK_SHARE) {
                if let Some((store, aisle, bay, board)) = world.turn_round_where(store, &mut rng, open) {
                    tracing::debug!(%store, aisle, bay, board, "a shopper put an item back turned round");
                }
            } else if let Some(taken) = world.shop_where(store, &mut rng, open) {
                let (store, aisle, bay, board) = &taken.shelf;
                tracing::debug!(%store, aisle, bay, board, product = taken.product, "a shopper took an item");
            }
        }
    }
}

/// The (aisle, bay, board) of `store`'s shelves with an open restocking
/// job, as the coordinator knows them.
async fn shelves_being_restocked(operator: &zenoh::Session, store: &StoreId) -> Vec<(u16, u16, u8)> {
    let query = Request::ListShelves(ShelfQuery { store: Some(store.clone()), limit: protocol::MAX_SHELF_PAGE, ..Default::default() });
    match fleet_link::request::<ShelfPage>(operator, &query, Duration::from_secs(5)).await {
        Ok(page) => page.shelves.iter().filter(|s| s.active_job.is_some()).map(|s| (s.id.aisle, s.id.bay, s.id.board)).collect(),
        Err(_) => Vec::new(),
    }
}

/// Scans every one of `stores` each `every` (as `coordinator scan --store`
/// does) until `stop`. A store with no known shelf yet is skipped.
pub async fn audit_round(operator: zenoh::Session, stores: Vec<StoreId>, every: Duration, mut stop: watch::Receiver<bool>) {
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await;
    loop {
        tokio::select! {
            _ = stop.wait_for(|s| *s) => return,
            _ = tick.tick() => {}
        }
        for store in &stores {
            let scan = Request::Scan(ShelfQuery { store: Some(store.clone()), limit: protocol::MAX_SHELF_PAGE, ..Default::default() });
            match fleet_link::request_reply(&operator, &scan, Duration::from_secs(5)).await {
                Ok(Reply::Queued(audits)) => println!("audit round in {store}: {} shelves to look at", audits.len()),
                Ok(other) => tracing::warn!(%store, reply = ?other, "unexpected reply to a scan"),
                Err(fleet_link::LinkError::Refused { message, .. }) => tracing::debug!(%store, message, "no audit queued"),
                Err(e) => tracing::warn!(%store, error = %e, "audit round not sent"),
            }
        }
    }
}
