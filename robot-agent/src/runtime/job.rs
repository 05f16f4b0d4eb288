//! One job attempt on the robot: fetch the program (cached per version),
//! plan the slots, place them one by one, and tell the runtime loop each
//! event. Pause holds the job between items; cancel and give-up end it
//! there.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::{JobEvent, SlotIndex};
use protocol::{JobId, ProgramRef, RestockJob, ShelfProgram};
use tokio::sync::{mpsc, watch};

use crate::executor::JobExecutor;

/// What the runtime tells a running job.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Control {
    pub cancel: bool,
    pub paused: bool,
    pub give_up: bool,
}

/// Program versions already fetched (a version never changes).
pub type ProgramCache = Arc<Mutex<HashMap<ProgramRef, ShelfProgram>>>;

/// What a job task needs besides the job.
pub struct JobContext<E> {
    pub session: zenoh::Session,
    /// The robot's own API key.
    pub api_key: String,
    pub timeout: Duration,
    pub executor: Arc<Mutex<E>>,
    pub programs: ProgramCache,
    pub events: mpsc::Sender<(JobId, u32, JobEvent)>,
}

/// Fetches a program version, from the cache or the coordinator.
async fn fetch_program(
    session: &zenoh::Session,
    api_key: &str,
    timeout: Duration,
    cache: &ProgramCache,
    reference: &ProgramRef,
) -> Result<ShelfProgram, String> {
    if let Some(p) = cache.lock().unwrap_or_else(|p| p.into_inner()).get(reference) {
        return Ok(p.clone());
    }
    let request = Request::GetProgram { id: reference.id.clone(), version: Some(reference.version) };
    match fleet_link::request_on::<ShelfProgram>(session, api_key, &request, timeout).await {
        Ok(program) if program.reference() == *reference => {
            cache.lock().unwrap_or_else(|p| p.into_inner()).insert(reference.clone(), program.clone());
            Ok(program)
        }
        Ok(other) => Err(format!("asked for program {reference}, got {}", other.reference())),
        Err(e) => Err(format!("cannot fetch program {reference}: {e}")),
    }
}

/// Waits while paused; the event that ends the job instead, if any.
async fn hold(control: &mut watch::Receiver<Control>, placed: u16) -> Option<Option<JobEvent>> {
    loop {
        let c = *control.borrow_and_update();
        if c.give_up {
            return Some(Some(JobEvent::Failed { reason: "lost contact with the coordinator".into(), placed }));
        }
        if c.cancel {
            return Some(Some(JobEvent::Cancelled { placed }));
        }
        if !c.paused {
            return None;
        }
        if control.changed().await.is_err() {
            return Some(None);
        }
    }
}

/// Runs one job attempt, sending events to the runtime loop.
pub async fn execute<E: JobExecutor>(job: RestockJob, attempt: u32, context: JobContext<E>, mut control: watch::Receiver<Control>) {
    let send = |event| {
        let events = context.events.clone();
        let id = job.id.clone();
        async move {
            let _ = events.send((id, attempt, event)).await;
        }
    };
    let program = match fetch_program(&context.session, &context.api_key, context.timeout, &context.programs, &job.program).await {
        Ok(p) => p,
        Err(reason) => return send(JobEvent::Failed { reason, placed: 0 }).await,
    };
    let lock = || context.executor.lock().unwrap_or_else(|p| p.into_inner());
    let plan = lock().plan(&job, &program);
    let slots = match plan {
        Ok(slots) => slots,
        Err(e) => return send(JobEvent::Failed { reason: e.to_string(), placed: 0 }).await,
    };
    let total = slots.len() as u16;
    send(JobEvent::Started { total }).await;
    let mut placed = 0u16;
    for slot in &slots {
        match hold(&mut control, placed).await {
            Some(Some(end)) => return send(end).await,
            Some(None) => return,
            None => {}
        }
        let outcome = lock().place(&job, &program, slot);
        match outcome {
            Ok(took) => tokio::time::sleep(took).await,
            Err(e) => return send(JobEvent::Failed { reason: e.to_string(), placed }).await,
        }
        placed += 1;
        send(JobEvent::Placed { slot: SlotIndex { row: slot.row, column: slot.column, stack: slot.stack }, placed, total }).await;
    }
    send(JobEvent::Completed { placed }).await;
}
