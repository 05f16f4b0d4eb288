//! `fleet-demo --sites` as a user runs it: headquarters and two stores,
//! the first store's WAN link cut and healed; the last line says the store
//! kept restocking during the cut, what was taught meanwhile, and that the
//! libraries converged with the one conflict named.

use std::process::Command;
use std::time::Duration;

#[test]
fn a_chain_keeps_restocking_through_a_wan_cut_and_converges_after_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("chain");
    let mut command = Command::new(env!("CARGO_BIN_EXE_fleet-demo"));
    // No jobs at the start: the job the store's manager schedules during
    // the cut is the one its robot runs while cut off.
    command.args([
        "--sites",
        "2",
        "--robots-per-site",
        "1",
        "--jobs",
        "0",
        "--cut-after-s",
        "3",
        "--wan-cut-s",
        "20",
        "--exit-after-s",
        "48",
        "--seconds-per-item",
        "0.02",
        "--http",
        "off",
        "--data",
        data.to_str().unwrap(),
    ]);
    let out = test_support::run(command, Duration::from_secs(180));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{}", String::from_utf8_lossy(&out.stderr));
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().expect("some output")).expect("last line is JSON");
    let sites = last["sites"].as_array().expect("sites");
    assert_eq!(sites.len(), 3, "headquarters and two stores: {last}");
    assert_eq!(last["cut_store"], "store-1");
    assert!(last["jobs_completed_during_cut"].as_u64().unwrap() > 0, "{stdout}");
    assert_eq!(last["programs_taught_during_cut"], 4, "{last}");
    assert_eq!(last["library_converged"], true, "{stdout}");
    assert!(last["convergence_s"].as_f64().is_some_and(|s| s < 20.0), "{last}");
    assert_eq!(last["conflicts"], 1, "{last}");
    // Every site holds every version: the samples, the two programs
    // taught during the cut and both siblings of the cereal boxes' v2.
    for site in sites {
        assert_eq!(site["library_versions"], 6, "{site}");
        assert_eq!(site["conflicts"], 1, "{site}");
    }
    assert!(sites[1]["wan_bytes_up"].as_u64().unwrap() > 0);
}
