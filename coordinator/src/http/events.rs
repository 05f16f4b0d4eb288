//! `/api/events`: the live feed as server-sent events, coalesced per flush
//! so 1,000 robots at 10 Hz stay a few small messages a second.

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::time::Duration;

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::Extension;
use futures::Stream;
use protocol::{JobRecord, RobotState};
use serde::Serialize;
use tokio::sync::broadcast;
use utoipa::ToSchema;

use super::auth::{Caller, STREAMS_PER_TOKEN};
use super::error::ApiError;
use super::AppState;

/// How often the event stream flushes what changed: every page updates
/// within a second, and 1,000 robots at 10 Hz become 4 messages a second.
pub const EVENT_FLUSH: Duration = Duration::from_millis(250);
/// Changes buffered per event-stream client before it must resynchronize.
pub const EVENT_BUFFER: usize = 8192;

/// One flush of the event stream: what changed since the last one.
#[derive(Debug, Default, Serialize, ToSchema)]
pub(super) struct FleetUpdate {
    robots: Vec<RobotState>,
    jobs: Vec<JobRecord>,
    /// Shelf locations whose record changed.
    shelves: Vec<protocol::ShelfRecord>,
    /// Shelf locations whose record is gone (a cancelled job's, on a
    /// shelf nothing saw).
    shelves_removed: Vec<protocol::ShelfId>,
    /// The program library (and so the prior) changed.
    programs: bool,
    /// Changes were dropped (a slow client): reload everything.
    resync: bool,
}

/// Server-sent events: one `fleet` event (a [`FleetUpdate`]) at most every
/// 250 ms while anything changes, each robot and job at its newest state.
#[utoipa::path(get, path = "/api/events", tag = "fleet", responses((status = 200, description = "text/event-stream of `fleet` events", body = FleetUpdate, content_type = "text/event-stream"), (status = 429, description = "This token follows too many streams")))]
pub(super) async fn events(
    State(s): State<AppState>,
    Extension(Caller(caller)): Extension<Caller>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    // The slot travels with the stream and is given back when it ends.
    let slot = s.access.open_stream(&caller.name).ok_or_else(|| {
        ApiError::with_status(StatusCode::TOO_MANY_REQUESTS, format!("token {} already follows {STREAMS_PER_TOKEN} event streams", caller.name))
    })?;
    let rx = s.changes.subscribe();
    let mut tick = tokio::time::interval(EVENT_FLUSH);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let stream = futures::stream::unfold((rx, s.stopping.clone(), tick, slot), |(mut rx, mut stopping, mut tick, slot)| async move {
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = stopping.wait_for(|s| *s) => return None,
            }
            let mut robots = BTreeMap::new();
            let mut jobs = BTreeMap::new();
            let mut shelves = BTreeMap::new();
            let mut update = FleetUpdate::default();
            loop {
                match rx.try_recv() {
                    Ok(changes) => {
                        robots.extend(changes.robots.iter().map(|r| (r.robot.clone(), r.clone())));
                        jobs.extend(changes.jobs.iter().map(|j| (j.job.id.clone(), j.clone())));
                        shelves.extend(changes.shelves.iter().map(|s| (s.id.clone(), s.clone())));
                        for id in &changes.shelves_removed {
                            shelves.remove(id);
                            if !update.shelves_removed.contains(id) {
                                update.shelves_removed.push(id.clone());
                            }
                        }
                        update.programs |= changes.programs;
                    }
                    Err(broadcast::error::TryRecvError::Empty) => break,
                    Err(broadcast::error::TryRecvError::Lagged(_)) => update.resync = true,
                    Err(broadcast::error::TryRecvError::Closed) => return None,
                }
            }
            update.robots = robots.into_values().collect();
            update.jobs = jobs.into_values().collect();
            update.shelves = shelves.into_values().collect();
            if update.robots.is_empty()
                && update.jobs.is_empty()
                && update.shelves.is_empty()
                && update.shelves_removed.is_empty()
                && !update.programs
                && !update.resync
            {
                continue;
            }
            let event = Event::default().event("fleet").json_data(&update).unwrap_or_else(|_| Event::default().event("resync"));
            return Some((Ok(event), (rx, stopping, tick, slot)));
        }
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}
