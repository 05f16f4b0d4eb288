//! The `pcd` target: under libFuzzer with the `engine` feature, else a
//! replayer of the files named on its command line.
#![cfg_attr(feature = "engine", no_main)]

#[cfg(feature = "engine")]
libfuzzer_sys::fuzz_target!(|data: &[u8]| fleet_fuzz::pcd(data));

#[cfg(not(feature = "engine"))]
fn main() {
    fleet_fuzz::replay_files(fleet_fuzz::pcd);
}
