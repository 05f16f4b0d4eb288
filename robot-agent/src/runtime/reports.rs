//! Job reports, delivered exactly in order: each is a query the coordinator
//! acknowledges only after writing the job to sled.

use std::collections::VecDeque;
use std::time::Duration;

use fleet_link::LinkError;
use protocol::messages::coordinator_to_client::Reply;
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport, RobotMessage};
use protocol::{wire, JobId, RobotId};
use tokio::sync::mpsc;

/// Queues one report for delivery.
pub fn queue_report(outbox: &mpsc::UnboundedSender<JobReport>, robot: &RobotId, job: &JobId, attempt: u32, seq: u32, event: JobEvent) {
    let report = JobReport { robot: robot.clone(), job: job.clone(), attempt, seq, event };
    if outbox.send(report).is_err() {
        tracing::error!(%robot, %job, "report outbox closed");
    }
}

#[derive(Debug, Default)]
pub struct DeliveryStats {
    pub retries: u64,
    pub undelivered: usize,
}

/// Delivers job reports in order, each as a query that the coordinator
/// acknowledges; an unacknowledged report is retried with backoff (100 ms
/// doubling to 2 s) and everything behind it waits, so reports buffered
/// during an outage are replayed in order once the coordinator is back.
/// Each delivered report's (job, attempt, seq) goes to `delivered`.
pub async fn deliver_reports(
    session: zenoh::Session,
    key: String,
    timeout: Duration,
    mut inbox: mpsc::UnboundedReceiver<JobReport>,
    delivered: mpsc::UnboundedSender<(JobId, u32, u32)>,
) -> DeliveryStats {
    let mut queue: VecDeque<JobReport> = VecDeque::new();
    let mut stats = DeliveryStats::default();
    let mut backoff = Duration::from_millis(100);
    let mut closed = false;
    loop {
        if queue.is_empty() {
            if closed {
                break;
            }
            match inbox.recv().await {
                Some(report) => queue.push_back(report),
                None => break,
            }
        }
        while let Ok(report) = inbox.try_recv() {
            queue.push_back(report);
        }
        let front = queue.front().expect("queue is not empty");
        let payload = wire::encode(&RobotMessage::Job(front.clone()));
        match acknowledged(&session, &key, payload, timeout).await {
            Ok(()) => {
                if let Some(done) = queue.pop_front() {
                    let _ = delivered.send((done.job, done.attempt, done.seq));
                }
                backoff = Duration::from_millis(100);
            }
            Err(why) => {
                stats.retries += 1;
                tracing::debug!(%key, %why, "report not acknowledged; retrying");
                // After shutdown, stop retrying once the inbox is closed and a
                // round of attempts failed.
                if inbox.is_closed() && closed {
                    break;
                }
                closed = inbox.is_closed();
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(2));
            }
        }
    }
    stats.undelivered = queue.len();
    stats
}

async fn acknowledged(session: &zenoh::Session, key: &str, payload: Vec<u8>, timeout: Duration) -> Result<(), LinkError> {
    match fleet_link::query::<Reply>(session, key, payload, timeout).await? {
        Reply::Done => Ok(()),
        // A refusal is final: retrying the same bytes cannot help.
        Reply::Error { kind, message } => {
            tracing::error!(?kind, message, "coordinator refused a report");
            Ok(())
        }
        other => Err(LinkError::Unexpected(format!("{other:?}"))),
    }
}
