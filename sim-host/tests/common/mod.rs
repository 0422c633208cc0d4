//! Helpers shared by the `sim-host` binary tests (`cli.rs`, `hil.rs`).
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `sim-host` binary under test.
pub fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_sim-host")
}

/// Runs `sim-host` with `args` to completion.
pub fn run(args: &[&str]) -> Output {
    Command::new(exe())
        .args(args)
        .output()
        .expect("sim-host runs")
}

/// Runs `sim-host` with `args` and the test-only fault injections `inject`
/// (`kill:3@500,nan:2@300`; the test build's `hil` reads them from `SIM_HOST_INJECT`).
pub fn run_injected(inject: &str, args: &[&str]) -> Output {
    Command::new(exe())
        .args(args)
        .env(hil::inject::ENV, inject)
        .output()
        .expect("sim-host runs")
}

/// Runs `sim-host` with `args`, stdin from `stdin`, killed (and the test failed) if it has not
/// ended within `limit`: for input that could make a careless reader wait forever.
pub fn run_within(args: &[&str], stdin: std::process::Stdio, limit: std::time::Duration) -> Output {
    let child = Command::new(exe())
        .args(args)
        .stdin(stdin)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sim-host runs");
    output_within(child, &format!("sim-host {args:?}"), limit)
}

/// `child`'s output once it has ended, killed (and the test failed, with `what` and its stderr)
/// if it has not ended within `limit`.
pub fn output_within(
    mut child: std::process::Child,
    what: &str,
    limit: std::time::Duration,
) -> Output {
    let until = std::time::Instant::now() + limit;
    while child.try_wait().expect("waitable").is_none() {
        if std::time::Instant::now() > until {
            let _ = child.kill();
            let o = child.wait_with_output().expect("killed");
            panic!(
                "{what} still ran after {limit:?}:\n{}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().expect("ended")
}

/// Whether this test may use what needs root (mount namespaces); when not, says so and asserts
/// that this is not CI (CI runs as root: a skip there would hide the test).
pub fn root_or_skip() -> bool {
    if nix::unistd::getuid().is_root() {
        return true;
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but this test needs root (CI runs as root)"
    );
    eprintln!("skipped: needs root for a mount namespace");
    false
}

/// Runs `sh -c script` in a mount namespace of its own (root only): a test mounts a small or
/// read-only tmpfs there for the `sim-host` it then execs, and nothing of it is seen outside.
pub fn unshared(script: &str) -> Output {
    Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", script])
        .output()
        .expect("unshare is installed (bash scripts/setup.sh --tests)")
}

/// [`run`], asserting success.
pub fn run_ok(args: &[&str]) -> Output {
    check_ok(args, run(args))
}

/// [`run_injected`], asserting success.
pub fn run_injected_ok(inject: &str, args: &[&str]) -> Output {
    check_ok(args, run_injected(inject, args))
}

fn check_ok(args: &[&str], o: Output) -> Output {
    assert!(
        o.status.success(),
        "sim-host {args:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// A run of `duration` seconds with the injections `inject` (may be empty) and the flags `extra`
/// into a fresh folder for test `name`, asserting success; the output folder.
pub fn run_for(name: &str, inject: &str, duration: &str, extra: &[&str]) -> PathBuf {
    let out = temp_dir(name).join("out");
    let mut args = vec![
        "run",
        "--duration",
        duration,
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run_injected_ok(inject, &args);
    out
}

/// The firmware's crate (its own workspace).
pub fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware")
}

/// A fresh, empty directory for test `name`, unique to this process.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sim-host-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The shipped paper scenario's text.
pub fn paper_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper.toml"))
        .unwrap()
}

/// `dir/summary.json`, parsed.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Builds the firmware (`firmware`, its own workspace) with the extra cargo
/// arguments `extra` (a board's features, a target folder) and returns its images by name
/// (`rehearsal`, `pil`), as cargo reports them: wherever `CARGO_TARGET_DIR` or a config puts
/// them.
pub fn build_firmware(extra: &[&std::ffi::OsStr]) -> std::collections::HashMap<String, PathBuf> {
    let dir = firmware_dir();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let build = Command::new(cargo)
        .current_dir(&dir)
        .args([
            "build",
            "--release",
            "--message-format=json-render-diagnostics",
        ])
        .args(extra)
        .output()
        .expect("cargo runs");
    assert!(
        build.status.success(),
        "firmware build failed:\n{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let images: std::collections::HashMap<String, PathBuf> = String::from_utf8_lossy(&build.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|m| m["reason"] == "compiler-artifact")
        .filter_map(|m| {
            let name = m["target"]["name"].as_str()?.to_owned();
            Some((name, PathBuf::from(m["executable"].as_str()?)))
        })
        .collect();
    for name in ["rehearsal", "pil"] {
        assert!(
            images.contains_key(name),
            "cargo reported no `{name}` image:\n{}",
            String::from_utf8_lossy(&build.stderr)
        );
    }
    images
}
