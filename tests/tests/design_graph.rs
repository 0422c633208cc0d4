//! docs/DESIGN.md's crate graph tells the truth: every crate of the workspace (and of the
//! firmware's own workspace) is drawn, and each one's arrows are exactly its normal dependencies
//! on the project's crates, as `cargo metadata` reports them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Graph = BTreeMap<String, BTreeSet<String>>;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

/// The workspaces whose crates the graph draws: the main one and the firmware's (excluded from
/// the main one: it builds for the Cortex-M4F only).
const MANIFESTS: [&str; 2] = ["Cargo.toml", "firmware/Cargo.toml"];

/// Each crate of the workspace of `manifest` and its normal dependencies on crates by path
/// (the project's own).
fn metadata(manifest: &Path, graph: &mut Graph) {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .arg("--manifest-path")
        .arg(manifest)
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo metadata --manifest-path {}: {}",
        manifest.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata's JSON");
    for p in m["packages"].as_array().expect("packages") {
        let deps = p["dependencies"]
            .as_array()
            .expect("dependencies")
            .iter()
            .filter(|d| d["kind"].is_null() && d["path"].is_string())
            .map(|d| d["name"].as_str().expect("a name").to_string())
            .collect();
        graph.insert(p["name"].as_str().expect("a name").to_string(), deps);
    }
}

/// The graph drawn in DESIGN.md's first code block under "The crates and their dependencies":
/// a line per crate, `[no_std|std] NAME [─► DEP, DEP…] [(what it is)] [[outside crates]]`.
fn drawn(design: &str) -> Graph {
    let section = design
        .split("## The crates and their dependencies")
        .nth(1)
        .expect("DESIGN.md has the section");
    let block = section
        .split("```")
        .nth(1)
        .expect("the section opens with the graph's code block");
    let mut graph = Graph::new();
    for line in block.lines().filter(|l| !l.trim().is_empty()) {
        let line = line.trim_start();
        let line = ["no_std ", "std "]
            .iter()
            .find_map(|col| line.strip_prefix(col))
            .unwrap_or(line)
            .trim_start();
        // What a crate is, or the outside crates it uses, never names one of ours.
        let line = line.split(['(', '[']).next().unwrap_or_default();
        let (name, deps) = match line.split_once('─') {
            Some((name, deps)) => (name, deps.trim_start_matches(['─', '►'])),
            None => (line, ""),
        };
        let deps = deps
            .split(',')
            .map(str::trim)
            .filter(|d| !d.is_empty())
            .map(String::from)
            .collect();
        let name = name.trim().to_string();
        assert!(
            graph.insert(name.clone(), deps).is_none(),
            "DESIGN.md draws {name} twice"
        );
    }
    graph
}

#[test]
fn the_design_graph_is_the_crates_dependencies() {
    let root = root();
    let mut actual = Graph::new();
    for m in MANIFESTS {
        metadata(&root.join(m), &mut actual);
    }
    let design = std::fs::read_to_string(root.join("docs/DESIGN.md")).expect("docs/DESIGN.md");
    let drawn = drawn(&design);
    let names = |g: &Graph| g.keys().cloned().collect::<BTreeSet<_>>();
    assert_eq!(
        names(&drawn),
        names(&actual),
        "DESIGN.md's graph draws these crates (left), the workspaces have these (right)"
    );
    for (name, deps) in &actual {
        assert_eq!(
            &drawn[name], deps,
            "{name}: DESIGN.md draws these arrows (left), Cargo.toml has these (right)"
        );
    }
}
