//! Scenario files (scenario/src: `lib.rs`, `file.rs`, `validate.rs`): any text, read as
//! `sim-host` reads a scenario (overlays merged, validated), is a scenario or an error, never a
//! panic; an error prints. An overlay's `base` names one of the shipped scenarios, which the
//! target holds in memory: no file is opened. A valid scenario is then
//! - checked as `sim-host check` checks it (over at most [`CHECK_TICKS`] ticks: a check's cost
//!   is bounded, but a long one would slow the fuzzer a hundredfold), its report rendered;
//! - written back as `scenario::generate` writes files (a `ScenarioFile` serialized) and read
//!   again: the same scenario.
#![no_main]

use libfuzzer_sys::fuzz_target;
use project_fuzz::read_scenario;
use scenario::{check, file::ScenarioFile, Scenario};

/// Most ticks a check looks at here: enough for its stride over the ticks to be more than one.
const CHECK_TICKS: u64 = 1_000;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let s = match Scenario::parse_with(text, "fuzz.toml", &read_scenario) {
        Ok(s) => s,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let findings = check::check_ticks(&s, s.ticks().min(CHECK_TICKS));
    let _ = findings.render(&s);
    let _ = (
        s.n_theta_d(),
        s.true_theta_d(),
        s.max_delay(),
        s.d_dot_gain(),
    );
    // The file as validation read it (overlays merged), written as generate writes one.
    let merged = scenario::merged_table_with(text, "fuzz.toml", None, &read_scenario)
        .expect("it was read once");
    let file: ScenarioFile = toml::Value::Table(merged)
        .try_into()
        .expect("it deserialized once");
    let written = toml::to_string(&file).expect("a scenario file serializes");
    let again = Scenario::parse_with(&written, "written.toml", &read_scenario)
        .unwrap_or_else(|e| panic!("a valid scenario written back is refused: {e}\n{written}"));
    // Debug, not ==: a NaN that validation lets through is still the same scenario.
    assert_eq!(format!("{again:?}"), format!("{s:?}"), "{written}");
});
