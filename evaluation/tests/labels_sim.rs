//! Items turned by 0°, 90°, 180° and −90° in a row at the front of a
//! board, both sensors, 0.5–1.2 m: each found once and nothing else, and
//! each label's side read within 15° of the truth, or, for an item seen
//! side-on with neither end in view, the label's axis within 15°.

use evaluation::labels_bench::run;

#[test]
fn turned_items_are_found_once_and_their_labels_read() {
    let results = run(1);
    assert!(!results.is_empty());
    let mut failures = Vec::new();
    for result in &results {
        println!("{}", serde_json::to_string(result).unwrap());
        let labels = &result.labels;
        let once = result.products_found == result.objects_true && result.missed == 0 && result.spurious == 0 && result.unknown == 0;
        let read = labels.within_15deg == labels.read && labels.sideways_axis_within_15deg == labels.sideways && labels.out_of_view == 0;
        if !(once && read && result.max_center_error_m <= 0.01) {
            failures.push(result.clone());
        }
    }
    // Most labels are read outright, not only their axis.
    let (read, all): (usize, usize) = results.iter().fold((0, 0), |(r, a), t| (r + t.labels.read, a + t.labels.products));
    assert!(read * 3 >= all * 2, "only {read} of {all} labels read");
    assert!(failures.is_empty(), "{failures:#?}");
}
