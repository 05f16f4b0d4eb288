//! One job attempt on the robot: fetch the program (cached per version),
//! plan the slots, run the fill loop ([`crate::fill`]) step by step, end
//! with one final look, and tell the runtime loop each event. Pause holds
//! the job between items; cancel and give-up end it there.
//!
//! Every executor call runs on a blocking thread ([`on_robot`]): a motion
//! of seconds (a ROS trajectory) never stalls the runtime's state,
//! commands or teaching, and a panic in the executor fails the attempt
//! ("robot software fault") instead of killing the job task unseen.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fleet_link::LinkError;

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::robot_to_coordinator::{JobEvent, SlotIndex};
use protocol::{JobId, ProgramRef, Quantity, RestockJob, ShelfProgram, Slot};
use tokio::sync::{mpsc, watch};

use crate::executor::{ExecError, JobExecutor};
use crate::fill::{FillEvent, FillLoop};

/// What the runtime tells a running job.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Control {
    pub cancel: bool,
    pub paused: bool,
    pub give_up: bool,
    /// The agent is shutting down: end after the step in flight (its item
    /// reported) and say nothing more; the coordinator takes the job back.
    pub shut_down: bool,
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
        if c.shut_down {
            return Some(None);
        }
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

/// Fencing before the next item: before the first, and then whenever the
/// last confirmation is older than the fence period, asks the coordinator whether the attempt is still this
/// robot's, holding (a safe point: nothing in the gripper, before the next
/// item) until it answers. `Some(event)` ends the job: it moved on, or the
/// runtime cancelled or gave it up meanwhile.
async fn fence<E>(
    context: &JobContext<E>,
    job: &JobId,
    attempt: u32,
    placed: u16,
    confirmed: &mut Option<Instant>,
    control: &mut watch::Receiver<Control>,
) -> Option<Option<JobEvent>> {
    let request = Request::ConfirmAttempt { job: job.clone(), attempt };
    let mut warned = false;
    while confirmed.is_none_or(|at| at.elapsed() >= context.fence_period) {
        match fleet_link::request_on::<()>(&context.session, &context.api_key, &request, context.timeout.min(Duration::from_secs(1))).await {
            Ok(()) => *confirmed = Some(Instant::now()),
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

/// Runs `work` on the executor on a blocking thread. A panic becomes
/// [`ExecError::Fault`]; the executor's lock, poisoned by it, is taken
/// back by the next call (the robot stays available).
pub async fn on_robot<E, T, F>(executor: &Arc<Mutex<E>>, work: F) -> Result<T, ExecError>
where
    E: JobExecutor,
    T: Send + 'static,
    F: FnOnce(&mut E) -> Result<T, ExecError> + Send + 'static,
{
    let executor = executor.clone();
    let task = tokio::task::spawn_blocking(move || {
        let mut executor = executor.lock().unwrap_or_else(|p| p.into_inner());
        work(&mut executor)
    });
    match task.await {
        Ok(result) => result,
        Err(e) if e.is_panic() => {
            let panic = e.into_panic();
            let message = panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned());
            let message = message.unwrap_or_else(|| "a panic without a message".into());
            tracing::error!(%message, "the executor panicked; the attempt fails");
            Err(ExecError::Fault(message))
        }
        Err(e) => Err(ExecError::Fault(e.to_string())),
    }
}

fn index(slot: &Slot) -> SlotIndex {
    SlotIndex { row: slot.row, column: slot.column, stack: slot.stack }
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
        Ok(p) => Arc::new(p),
        Err(reason) => return send(JobEvent::Failed { reason, placed: 0 }).await,
    };
    let shared = Arc::new(job.clone());
    let (j, p) = (shared.clone(), program.clone());
    if job.quantity == Quantity::Audit {
        // An audit looks and reports; it places nothing.
        return match on_robot(&context.executor, move |e| e.audit(&j, &p)).await {
            Ok(findings) => {
                send(JobEvent::Started { total: 0 }).await;
                send(JobEvent::Inspected(findings)).await;
                send(JobEvent::Completed { placed: 0 }).await
            }
            Err(e) => send(JobEvent::Failed { reason: e.to_string(), placed: 0 }).await,
        };
    }
    let slots = match on_robot(&context.executor, move |e| e.plan(&j, &p)).await {
        Ok(slots) => slots,
        Err(e) => return send(JobEvent::Failed { reason: e.to_string(), placed: 0 }).await,
    };
    let total = slots.len() as u16;
    send(JobEvent::Started { total }).await;
    let mut fill = FillLoop::new(slots);
    // Not the assignment itself but the coordinator's answer confirms the
    // first item: the coordinator sends an assignment before it is on disk
    // and answers a confirmation only once it is, so a robot never places
    // for an assignment a crash could take back.
    let mut confirmed = None;
    while !fill.is_done() {
        match hold(&mut control, fill.slots_placed()).await {
            Some(Some(end)) => return send(end).await,
            Some(None) => return,
            None => {}
        }
        match fence(&context, &job.id, attempt, fill.slots_placed(), &mut confirmed, &mut control).await {
            Some(Some(end)) => return send(end).await,
            Some(None) => return,
            None => {}
        }
        let (j, p, todo) = (shared.clone(), program.clone(), fill.todo().to_vec());
        let step = on_robot(&context.executor, move |e| e.place_next(&j, &p, &todo)).await;
        match fill.on_step(step) {
            Ok(events) => {
                for event in events {
                    match event {
                        FillEvent::Placed { slot, placed } => send(JobEvent::Placed { slot: index(&slot), placed: placed.min(total), total }).await,
                        FillEvent::Skipped { slot, reason } => {
                            tracing::info!(job = %job.id, row = slot.row, column = slot.column, stack = slot.stack, %reason, "slot skipped");
                            send(JobEvent::Skipped { slot: index(&slot), reason: reason.to_string() }).await
                        }
                    }
                }
            }
            Err(e) => return send(JobEvent::Failed { reason: e.to_string(), placed: fill.slots_placed().min(total) }).await,
        }
    }
    let placed = fill.slots_placed().min(total);
    // The final look: what the coordinator records of the shelf, and what
    // counts as verified.
    let (j, p) = (shared.clone(), program.clone());
    match on_robot(&context.executor, move |e| e.audit(&j, &p)).await {
        Ok(findings) => {
            let verified = fill.verified(&findings).min(placed);
            send(JobEvent::Inspected(findings)).await;
            send(JobEvent::Verified { verified }).await;
        }
        Err(e) => tracing::warn!(job = %job.id, error = %e, "the final look failed; the shelf record keeps the placements"),
    }
    if fill.nothing_reachable() {
        let (slot, reason) = &fill.skipped[0];
        let reason = format!(
            "no goal slot is reachable with this program's actions ({} skipped; row {}, column {}, stack {}: {reason})",
            fill.skipped.len(),
            slot.row,
            slot.column,
            slot.stack
        );
        return send(JobEvent::Failed { reason, placed: 0 }).await;
    }
    send(JobEvent::Completed { placed }).await;
}
