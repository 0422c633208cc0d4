//! `sim-host check`: validates a scenario and prints its graph, delay and gain findings.

use crate::input::{load, InputError};
use std::path::{Path, PathBuf};

/// Prints the findings on `scenario` (the built-in paper scenario when `None`), as JSON when
/// `json`.
pub fn check(scenario: Option<&Path>, json: bool) -> Result<(), InputError> {
    let s = load(scenario)?;
    let f = scenario::check::check(&s);
    let text = if json {
        serde_json::to_string_pretty(&f).expect("findings serialize") + "\n"
    } else {
        f.render(&s)
    };
    // A reader that stops early (`| head`) is not an error of ours.
    match std::io::Write::write_all(&mut std::io::stdout().lock(), text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(InputError::File {
            path: PathBuf::from("(standard output)"),
            cause: e,
        }),
        _ => Ok(()),
    }
}
