//! The job table's index by state: the ids of each state's jobs, in id
//! order. Dispatch, the waiting reasons and the gauges read the queued set
//! instead of scanning every job ever run, and a listing filtered by state
//! pages through its set.

use std::collections::{BTreeMap, BTreeSet};

use protocol::{JobId, JobStateKind};

#[derive(Debug, Default)]
pub(super) struct JobIndex {
    by_state: BTreeMap<JobStateKind, BTreeSet<JobId>>,
}

impl JobIndex {
    /// A job moved from `old` (`None`: new) to `new`.
    pub(super) fn moved(&mut self, id: &JobId, old: Option<JobStateKind>, new: JobStateKind) {
        if old == Some(new) {
            return;
        }
        if let Some(old) = old {
            if let Some(set) = self.by_state.get_mut(&old) {
                set.remove(id);
            }
        }
        self.by_state.entry(new).or_default().insert(id.clone());
    }

    /// The ids of `kind`'s jobs, in id order.
    pub(super) fn ids(&self, kind: JobStateKind) -> impl DoubleEndedIterator<Item = &JobId> + '_ {
        self.by_state.get(&kind).into_iter().flatten()
    }

    pub(super) fn count(&self, kind: JobStateKind) -> usize {
        self.by_state.get(&kind).map_or(0, BTreeSet::len)
    }

    /// Every state with its count.
    pub(super) fn counts(&self) -> impl Iterator<Item = (JobStateKind, usize)> + '_ {
        self.by_state.iter().filter(|(_, s)| !s.is_empty()).map(|(k, s)| (*k, s.len()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_is_in_the_set_of_its_state_only() {
        let mut index = JobIndex::default();
        let a = JobId::new("job-a").unwrap();
        let b = JobId::new("job-b").unwrap();
        index.moved(&b, None, JobStateKind::Queued);
        index.moved(&a, None, JobStateKind::Queued);
        assert_eq!(index.ids(JobStateKind::Queued).collect::<Vec<_>>(), [&a, &b]);
        index.moved(&a, Some(JobStateKind::Queued), JobStateKind::Running);
        index.moved(&a, Some(JobStateKind::Running), JobStateKind::Completed);
        assert_eq!(index.count(JobStateKind::Queued), 1);
        assert_eq!(index.count(JobStateKind::Running), 0);
        assert_eq!(index.counts().collect::<Vec<_>>(), [(JobStateKind::Queued, 1), (JobStateKind::Completed, 1)]);
    }
}
