//! The sweep on a real Slurm (`scripts/slurm-demo.sh`): munge, a controller and two compute
//! daemons on the network-namespace test hosts, the shipped sweep as an array job and its
//! dependent merge, and the merged sweep.csv equal to the one-machine sweep's byte for byte.
//! Needs root; where Slurm cannot run (exit 77) the test says why and passes without running,
//! except under `CI=true`: CI runs as root, and a skip there would hide that it never ran.

mod common;

use std::path::Path;
use std::process::Command;

#[test]
fn a_sweep_as_a_slurm_array_job_merges_into_the_one_machine_sweep() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/slurm-demo.sh");
    let o = Command::new("bash")
        .arg(&script)
        .args(["--sim-host", common::exe()])
        .output()
        .expect("bash runs");
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    if o.status.code() == Some(77) {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true but the Slurm demo could not run: {err}"
        );
        eprintln!("skipped: {err}");
        return;
    }
    assert!(o.status.success(), "slurm-demo failed:\n{out}\n{err}");
    // Both files' md5, equal; four shards on the two compute hosts, each completed.
    let sums: Vec<&str> = out
        .lines()
        .filter(|l| l.ends_with("sweep.csv"))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(sums.len(), 2, "{out}");
    assert_eq!(sums[0], sums[1], "{out}");
    let shards: Vec<&str> = out.lines().filter(|l| l.contains("COMPLETED")).collect();
    assert_eq!(shards.len(), 4, "{out}");
    for node in ["tsca", "tscb"] {
        assert!(
            shards.iter().any(|l| l.contains(node)),
            "no shard on {node}: {out}"
        );
    }
    assert!(err.contains("byte for byte"), "{err}");
}
