//! Sweep files (sweep/src/spec.rs): any text, read as `sim-host sweep` reads a sweep file (from
//! `scenarios/sweeps/`), is a sweep or an error, never a panic; an error prints. Its `base` and
//! `grid.scenarios` name the shipped scenarios, which the target holds in memory: no file is
//! opened. A valid sweep's first and last samples are then drawn and read as scenarios (as a
//! run does before it starts); a sample never names a base (that would be read from disk).
#![no_main]

use libfuzzer_sys::fuzz_target;
use project_fuzz::read_scenario;
use std::path::Path;
use sweep::spec::MAX_RUNS;
use sweep::Sweep;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let dir = Path::new("scenarios/sweeps");
    let sweep = match Sweep::parse_with(text, "fuzz.toml", Some(dir), &read_scenario) {
        Ok(s) => s,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let samples = sweep.total_samples();
    assert!(samples >= 1);
    assert!(samples * sweep.controllers.len() as u64 <= MAX_RUNS);
    for sample in [0, samples - 1] {
        let job = sweep.job(sample, sweep.controllers[0]);
        assert!(job.point < sweep.points());
        let _ = sweep.point_label(job.point);
        let (table, _) = sweep.sample_table(sample);
        assert!(!table.contains_key("base"), "sample {sample} names a base");
        if let (Err(e), _) = sweep.scenario(sample) {
            let _ = e.to_string();
        }
    }
});
