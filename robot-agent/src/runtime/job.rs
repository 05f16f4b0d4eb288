//! One job attempt on the robot: fetch the program (cached per version),
//! plan the slots, place them one by one, and tell the runtime loop each
//! event. Pause holds the job between items; cancel and give-up end it
//! there.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fleet_link::LinkError;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::{JobEvent, SlotIndex};
use protocol::{JobId, ProgramRef, Quantity, RestockJob, ShelfProgram};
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
    /// How long a confirmation of the attempt's ownership is trusted.
    pub fence_period: Duration,
}

/// How often an unanswered confirmation is asked again.
const FENCE_RETRY: Duration = Duration::from_millis(200);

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

/// Fencing before the next item: when the last confirmation is older than
/// the fence period, asks the coordinator whether the attempt is still this
/// robot's, holding (a safe point: nothing in the gripper, before the next
/// item) until it answers. `Some(event)` ends the job: it moved on, or the
/// runtime cancelled or gave it up meanwhile.
async fn fence<E>(
    context: &JobContext<E>,
    job: &JobId,
    attempt: u32,
    placed: u16,
    confirmed: &mut Instant,
    control: &mut watch::Receiver<Control>,
) -> Option<Option<JobEvent>> {
    let request = Request::ConfirmAttempt { job: job.clone(), attempt };
    let mut warned = false;
    while confirmed.elapsed() >= context.fence_period {
        match fleet_link::request_on::<()>(&context.session, &context.api_key, &request, context.timeout.min(Duration::from_secs(1))).await {
            Ok(()) => *confirmed = Instant::now(),
            Err(LinkError::Refused { message, .. }) => {
                tracing::warn!(%job, attempt, %message, "fenced: the job moved on while this robot was cut off; stopping before the next item");
                return Some(Some(JobEvent::Failed { reason: format!("fenced: {message}"), placed }));
            }
            Err(error) => {
                if !warned {
                    tracing::warn!(%job, attempt, %error, "cannot confirm the job with the coordinator; holding before the next item");
                    warned = true;
                }
                if let Some(end) = hold(control, placed).await {
                    return Some(end);
                }
                tokio::select! {
                    _ = tokio::time::sleep(FENCE_RETRY) => {}
                    _ = control.changed() => {}
                }
            }
        }
    }
    None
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
    if job.quantity == Quantity::Audit {
        // An audit looks and reports; it places nothing.
        let findings = lock().audit(&job, &program);
        return match findings {
            Ok(findings) => {
                send(JobEvent::Started { total: 0 }).await;
                send(JobEvent::Inspected(findings)).await;
                send(JobEvent::Completed { placed: 0 }).await
            }
            Err(e) => send(JobEvent::Failed { reason: e.to_string(), placed: 0 }).await,
        };
    }
    let plan = lock().plan(&job, &program);
    let slots = match plan {
        Ok(slots) => slots,
        Err(e) => return send(JobEvent::Failed { reason: e.to_string(), placed: 0 }).await,
    };
    let total = slots.len() as u16;
    send(JobEvent::Started { total }).await;
    let mut placed = 0u16;
    // The assignment itself is the first confirmation.
    let mut confirmed = Instant::now();
    for slot in &slots {
        match hold(&mut control, placed).await {
            Some(Some(end)) => return send(end).await,
            Some(None) => return,
            None => {}
        }
        match fence(&context, &job.id, attempt, placed, &mut confirmed, &mut control).await {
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
