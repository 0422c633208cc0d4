//! The controller core builds for a Cortex-M4F (`thumbv7em-none-eabihf`): no std, no alloc.

use std::path::Path;
use std::process::Command;

#[test]
fn controller_builds_for_thumbv7em_none_eabihf() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    // A separate target dir: the outer `cargo test` may still hold the main one's lock.
    let out = Command::new(cargo)
        .current_dir(root)
        .args([
            "build",
            "--release",
            "-p",
            "controller",
            "--target",
            "thumbv7em-none-eabihf",
        ])
        .arg("--target-dir")
        .arg(root.join("target").join("thumbv7em-check"))
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "controller does not build for thumbv7em-none-eabihf:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
