//! Records written by earlier versions, read into today's types: a store
//! from before a field was added still opens, and its next write upgrades
//! the record. postcard is positional, so each older layout is spelled out.

use protocol::messages::robot_to_coordinator::SlotIndex;
use protocol::{
    JobId, JobRecord, JobState, JobTransition, ProgramRef, Progress, RestockJob, SeenBy, ShelfGeometry, ShelfId, ShelfRecord, TimestampMs, Validate,
};
use serde::Deserialize;

/// A job record before `cause` (jobs the coordinator creates itself).
#[derive(Deserialize)]
struct JobRecordWithoutCause {
    job: RestockJob,
    state: JobState,
    attempt: u32,
    progress: Progress,
    placed_before: u16,
    waiting: Option<String>,
    history: Vec<JobTransition>,
}

/// A job record before `outcome` (skipped slots, the verified count):
/// the fields before `cause`, then the cause (postcard lays a nested
/// struct's fields out as if they were the outer one's).
#[derive(Deserialize)]
struct JobRecordWithoutOutcome {
    before: JobRecordWithoutCause,
    cause: Option<protocol::JobCause>,
}

impl JobRecordWithoutCause {
    fn upgrade(self, cause: Option<protocol::JobCause>) -> JobRecord {
        JobRecord {
            job: self.job,
            state: self.state,
            attempt: self.attempt,
            progress: self.progress,
            placed_before: self.placed_before,
            waiting: self.waiting,
            history: self.history,
            cause,
            outcome: Default::default(),
        }
    }
}

/// Decodes `body` as today's `T`, or as the older layout `Old` (with no
/// bytes left over) upgraded by `upgrade`; then validates it. The error is
/// today's decoding error.
fn decode_either<T, Old>(body: &[u8], upgrade: impl FnOnce(Old) -> T) -> Result<T, String>
where
    T: serde::de::DeserializeOwned + Validate,
    Old: serde::de::DeserializeOwned,
{
    let record = match postcard::from_bytes::<T>(body) {
        Ok(record) => record,
        Err(today) => match postcard::take_from_bytes::<Old>(body) {
            Ok((old, [])) => upgrade(old),
            _ => return Err(today.to_string()),
        },
    };
    record.validate().map_err(|e| e.to_string())?;
    Ok(record)
}

/// Decodes a job record body in today's layout or an older one: without
/// the outcome, or without the cause as well.
pub(crate) fn decode_job(body: &[u8]) -> Result<JobRecord, String> {
    decode_either(body, |old: JobRecordWithoutOutcome| old.before.upgrade(old.cause))
        .or_else(|today| decode_either(body, |old: JobRecordWithoutCause| old.upgrade(None)).map_err(|_| today))
}

/// A shelf record before the audit details (hidden, off-slot, foreign).
#[derive(Deserialize)]
struct ShelfRecordWithoutAuditDetails {
    id: ShelfId,
    geometry: ShelfGeometry,
    program: ProgramRef,
    product: String,
    slots: u16,
    filled: Vec<SlotIndex>,
    fill_ratio: f32,
    seen_ms: TimestampMs,
    seen_by: Option<SeenBy>,
    active_job: Option<JobId>,
}

/// A shelf record before audits reported labels turned away (nested,
/// laid out as the outer record's fields).
#[derive(Deserialize)]
struct ShelfRecordWithoutLabels {
    before: ShelfRecordWithoutAuditDetails,
    hidden: Vec<SlotIndex>,
    off_slot: Vec<SlotIndex>,
    foreign: u16,
}

/// Decodes a shelf record body in today's layout or an older one: without
/// the labels turned, or without any audit details.
pub(crate) fn decode_shelf(body: &[u8]) -> Result<ShelfRecord, String> {
    decode_either(body, |old: ShelfRecordWithoutLabels| ShelfRecord { hidden: old.hidden, off_slot: old.off_slot, foreign: old.foreign, ..upgrade(old.before) })
        .or_else(|today| decode_either(body, upgrade).map_err(|_| today))
}

fn upgrade(old: ShelfRecordWithoutAuditDetails) -> ShelfRecord {
    ShelfRecord {
        id: old.id,
        geometry: old.geometry,
        program: old.program,
        product: old.product,
        slots: old.slots,
        filled: old.filled,
        fill_ratio: old.fill_ratio,
        seen_ms: old.seen_ms,
        seen_by: old.seen_by,
        active_job: old.active_job,
        hidden: Vec::new(),
        off_slot: Vec::new(),
        foreign: 0,
        label_turned: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::*;

    fn record() -> JobRecord {
        let job = RestockJob {
            id: JobId::new("job-1").unwrap(),
            store: StoreId::new("s").unwrap(),
            shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
            program: ProgramRef { id: ProgramId::new("p").unwrap(), version: 1 },
            quantity: Quantity::Fill,
            priority: 1,
            created_ms: 5,
            not_before_ms: None,
            deadline_ms: None,
        };
        JobRecord::queued(job, 5)
    }

    /// A job an audit made the coordinator create.
    fn caused_record() -> JobRecord {
        let mut caused = record();
        caused.cause = Some(JobCause::Audit {
            audit: JobId::new("job-0").unwrap(),
            robot: RobotId::new("fetch-1").unwrap(),
            seen_ms: 4,
            filled: 2,
            slots: 10,
            threshold_pct: 70,
        });
        caused
    }

    #[test]
    fn a_record_without_a_cause_reads_as_submitted_by_a_client() {
        let mut bytes = postcard::to_stdvec(&record()).unwrap();
        // Today's layout ends with the cause (`None`: one zero byte) and the
        // outcome (no skipped slots, no verified count: two zero bytes).
        assert_eq!(bytes.split_off(bytes.len() - 3), [0, 0, 0]);
        assert_eq!(decode_job(&bytes).unwrap(), record());
    }

    #[test]
    fn a_record_without_an_outcome_keeps_its_cause() {
        let caused = caused_record();
        let mut bytes = postcard::to_stdvec(&caused).unwrap();
        assert_eq!(bytes.split_off(bytes.len() - 2), [0, 0]);
        assert_eq!(decode_job(&bytes).unwrap(), caused);
        let mut skipped = caused.clone();
        skipped.outcome =
            JobOutcome { skipped: vec![SkippedSlot { slot: SlotIndex { row: 4, column: 2, stack: 0 }, reason: "unreachable".into() }], verified: Some(3) };
        assert_eq!(decode_job(&postcard::to_stdvec(&skipped).unwrap()).unwrap(), skipped);
    }

    #[test]
    fn a_shelf_record_without_audit_details_reads_with_none() {
        let shelf = ShelfRecord {
            id: ShelfId { store: StoreId::new("s").unwrap(), aisle: 1, bay: 2, board: 3 },
            geometry: ShelfGeometry::default(),
            program: ProgramRef { id: ProgramId::new("p").unwrap(), version: 1 },
            product: "tin can".into(),
            slots: 4,
            filled: vec![SlotIndex { row: 0, column: 0, stack: 0 }],
            fill_ratio: 0.25,
            seen_ms: 9,
            seen_by: None,
            active_job: None,
            hidden: Vec::new(),
            off_slot: Vec::new(),
            foreign: 0,
            label_turned: Vec::new(),
        };
        let mut bytes = postcard::to_stdvec(&shelf).unwrap();
        // Today's layout ends with two empty lists, a zero count and
        // another empty list.
        assert_eq!(bytes.split_off(bytes.len() - 4), [0, 0, 0, 0]);
        assert_eq!(decode_shelf(&bytes).unwrap(), shelf);
        let mut detailed = shelf.clone();
        detailed.foreign = 2;
        detailed.hidden = vec![SlotIndex { row: 1, column: 0, stack: 0 }];
        let mut bytes = postcard::to_stdvec(&detailed).unwrap();
        // Without the labels turned, the audit details are kept.
        assert_eq!(bytes.pop(), Some(0));
        assert_eq!(decode_shelf(&bytes).unwrap(), detailed);
        detailed.label_turned = vec![SlotIndex { row: 0, column: 1, stack: 0 }];
        assert_eq!(decode_shelf(&postcard::to_stdvec(&detailed).unwrap()).unwrap(), detailed);
    }

    #[test]
    fn todays_records_keep_their_cause_and_bad_bytes_are_refused() {
        let caused = caused_record();
        let bytes = postcard::to_stdvec(&caused).unwrap();
        assert_eq!(decode_job(&bytes).unwrap(), caused);
        assert!(decode_job(&bytes[..bytes.len() - 5]).is_err());
        let mut trailing = postcard::to_stdvec(&record()).unwrap();
        trailing.pop();
        trailing.extend_from_slice(&[7, 7]);
        assert!(decode_job(&trailing).is_err());
    }
}
