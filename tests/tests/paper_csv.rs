//! The paper runs' `timeseries.csv`, bit for bit: their md5s are pinned, so a change that moves
//! one bit of any recorded value (an operation reordered, a time computed another way, another
//! sin) fails here, not in a reader's comparison months later. The f64 one is the md5 that
//! docs/HIL.md and docs/BENCHMARKS.md quote; `sim-host run --mode in-process` writes the same
//! bytes (the HIL and PIL tests compare their runs with it).
//!
//! A change that is meant to move them updates the pins and says why in its commit.

use md5::{Digest, Md5};
use scenario::Scenario;
use sim::{simulate, ControllerKind, Ending, FloatType, InProcess};
use std::path::Path;

/// The md5 of the CSV of `scenario` run in process with `kind` in `float`.
fn csv_md5(scenario: &Scenario, kind: ControllerKind, float: FloatType) -> String {
    let mut bank = InProcess::new(scenario, kind, float).expect("the scenario builds");
    let mut csv = Vec::new();
    let outcome = simulate(scenario, &mut bank, &mut csv, |_| true).expect("writes to memory");
    assert!(
        matches!(outcome.ending, Ending::Complete),
        "{:?}",
        outcome.ending
    );
    Md5::digest(&csv)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn scenario_file(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_paper_runs_csvs_keep_every_bit() {
    let paper = Scenario::paper();
    for (what, got, pinned) in [
        (
            "paper, f64",
            csv_md5(&paper, ControllerKind::Paper, FloatType::F64),
            "d8b07fc56d7255d25fe5e4d9027c03a6",
        ),
        (
            "paper, f32",
            csv_md5(&paper, ControllerKind::Paper, FloatType::F32),
            F32_MD5,
        ),
        (
            "paper, chain rule (scenarios/paper-chain-rule.toml), f64",
            csv_md5(
                &scenario_file("paper-chain-rule.toml"),
                ControllerKind::Paper,
                FloatType::F64,
            ),
            CHAIN_RULE_MD5,
        ),
        (
            "baseline controller, f64",
            csv_md5(&paper, ControllerKind::Baseline, FloatType::F64),
            BASELINE_MD5,
        ),
    ] {
        assert_eq!(got, pinned, "{what}: the CSV moved");
    }
}

// Pinned from `sim-host run --mode in-process` of the build before the house step's crate moves
// (`5a8b046`), which this one reproduces byte for byte.
const F32_MD5: &str = "deabe9801102370d8266a52299fd9210";
const CHAIN_RULE_MD5: &str = "6852be0f33abad6b2300e4e9cc8ceb17";
const BASELINE_MD5: &str = "f8f4ff6c061c68333dc8c370604d0309";
