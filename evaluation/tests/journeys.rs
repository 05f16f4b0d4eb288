//! Teach to run, the small matrix of `bench-journeys`: arrangements taught
//! through the HTTP teach API, scheduled and run by a simulated Fetch with
//! an arm. Every case completes with every slot placed, or is refused at
//! confirm naming the slots out of reach; saved as partial, such a program
//! runs to completion skipping exactly those slots.

use evaluation::journeys::{matrix, run, Outcome};

#[test]
fn taught_programs_run_or_are_refused_when_taught() {
    let cases = matrix(true);
    assert!(cases.len() >= 4, "both shelves, one row and fill depth");
    let report = run(&cases).expect("the journeys ran");
    for case in &report.cases {
        match &case.outcome {
            Outcome::Completed { placed, total, .. } => assert_eq!(placed, total, "{}", case.case),
            Outcome::Refused { slots, unreached, partial_run } => {
                assert!(!unreached.is_empty() && unreached.len() < usize::from(*slots), "{}: {unreached:?} of {slots}", case.case);
                match &**partial_run {
                    Outcome::Completed { placed, total, .. } => {
                        assert_eq!(usize::from(*placed) + unreached.len(), usize::from(*total), "{}: the partial run skips only the named slots", case.case)
                    }
                    other => panic!("{}: the partial program did not complete: {other:?}", case.case),
                }
            }
            other => panic!("{}: {other:?}", case.case),
        }
    }
    assert_eq!((report.failed, report.failed_with_nothing_placed), (0, 0));
    assert!(report.completed >= 1 && report.refused >= 1, "the matrix has both kinds: {report:?}");
}
