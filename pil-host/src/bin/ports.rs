//! `ports`: docs/PORTING.md's matrix, measured. Every port's firmware built (a board in a
//! float, [`Port::MATRIX`]), its self-test run under QEMU, one line each; `--doc FILE` rewrites the table after the file's
//! `<!-- ports-table -->` marker, `--json FILE` writes the measurements (`scripts/measure.sh`'s
//! numbers read them). Exit 0 only when every port built and passed; the files are written
//! only then. `--lint` instead runs clippy on every port's build and every real board's
//! (`ports::BOARDS`, build-only: CI).

use pil_host::ports::{self, Measured};
use pil_host::Port;
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let (mut doc, mut json) = (None, None);
    let mut args = std::env::args().skip(1);
    let usage = || {
        eprintln!("usage: ports [--doc docs/PORTING.md] [--json FILE] | ports --lint");
        ExitCode::from(2)
    };
    if std::env::args().nth(1).as_deref() == Some("--lint") {
        if std::env::args().len() > 2 {
            return usage();
        }
        return lint();
    }
    while let Some(a) = args.next() {
        let slot = match a.as_str() {
            "--doc" => &mut doc,
            "--json" => &mut json,
            _ => return usage(),
        };
        let Some(path) = args.next() else {
            return usage();
        };
        *slot = Some(PathBuf::from(path));
    }
    let mut measured = Vec::new();
    for port in Port::MATRIX {
        let name = ports::name(port.board);
        match Measured::measure(port) {
            Ok(p) => {
                let t = &p.test;
                let (a, b) = p.worst.fit();
                println!(
                    "{name} {} {}: {}, {} instructions per step p50 (max {}; chain rule {}, max {}; worst case {} at {} neighbours, {a:.0} + {b:.0}·n, refused at most {}), {} B stack, {} B flash, {} B state",
                    t.core,
                    t.float,
                    if t.passed { "PASS" } else { "FAIL" },
                    t.literal.p50,
                    t.literal.max,
                    t.chain_rule.p50,
                    t.chain_rule.max,
                    p.worst.at_capacity(),
                    shared::MAX_NEIGHBOURS,
                    p.worst.refused_max(),
                    t.literal.stack,
                    p.flash,
                    t.state
                );
                measured.push(p);
            }
            Err(e) => println!("{name} {}: FAIL: {e}", ports::name(port.float)),
        }
    }
    let failed = measured.len() < Port::MATRIX.len() || measured.iter().any(|p| !p.test.passed);
    if failed {
        return ExitCode::FAILURE;
    }
    if let Some(doc) = &doc {
        let mut rows = vec![ports::table_head()];
        rows.extend(measured.iter().map(Measured::row));
        if let Err(e) = rewrite(doc, &rows) {
            eprintln!("ports: {}: {e}", doc.display());
            return ExitCode::FAILURE;
        }
        println!("ports: {} rewritten", doc.display());
    }
    if let Some(json) = &json {
        let text = serde_json::to_string_pretty(&measured).expect("plain data serializes");
        if let Err(e) = std::fs::write(json, text) {
            eprintln!("ports: {}: {e}", json.display());
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}

/// Clippy on every port's build and every real board's; exit 0 only when all are clean.
fn lint() -> ExitCode {
    let mut failed = false;
    for port in Port::MATRIX {
        if let Err(e) = ports::lint(port) {
            eprintln!("{e}");
            failed = true;
        }
    }
    for board in &ports::BOARDS {
        if let Err(e) = ports::lint_board(board) {
            eprintln!("{e}");
            failed = true;
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// The table after `doc`'s marker replaced by `rows`.
fn rewrite(doc: &std::path::Path, rows: &[String]) -> std::io::Result<()> {
    let text = std::fs::read_to_string(doc)?;
    let marker = "<!-- ports-table -->";
    let Some(at) = text.find(marker) else {
        return Err(std::io::Error::other(format!("no `{marker}` marker")));
    };
    let (head, rest) = text.split_at(at + marker.len());
    let rest = rest.trim_start_matches('\n');
    let table_len: usize = rest
        .lines()
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.len() + 1)
        .sum();
    let after = rest[table_len.min(rest.len())..].trim_start_matches('\n');
    let new = format!("{head}\n{}\n\n{after}", rows.join("\n"));
    std::fs::write(doc, new)
}
