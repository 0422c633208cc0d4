//! A shard folder's manifest and rows (sweep/src/shard.rs), as `sim-host sweep-merge` reads
//! them: the manifest is one or an error naming its line; the rows file, decoded as the shard
//! the manifest names (1/1 when it names none or one that does not cut the sweep), is that
//! shard's rows, every one the run at its place, or an error; never a panic. Rows decoded are
//! written back and decode to the same rows. The sweep is `SHARD_SWEEP`, held in memory.
#![no_main]

use libfuzzer_sys::fuzz_target;
use project_fuzz::{split_shard_input, SHARD_SWEEP};
use std::path::Path;
use std::sync::LazyLock;
use sweep::shard::{decode_rows, encode_rows, parse_manifest, Shard};
use sweep::Sweep;

static SWEEP: LazyLock<Sweep> =
    LazyLock::new(|| Sweep::parse(SHARD_SWEEP, "fuzz.toml", None).expect("the sweep is valid"));

fuzz_target!(|data: &[u8]| {
    let sweep = &*SWEEP;
    let total = sweep.total_samples();
    let (manifest, rows) = split_shard_input(data);
    let named = std::str::from_utf8(manifest).ok().and_then(|text| {
        match parse_manifest(text, Path::new("shard.toml")) {
            Ok(m) => Shard::new(m.shard, m.shards, total).ok(),
            Err(e) => {
                let _ = e.to_string();
                None
            }
        }
    });
    let shard = named.unwrap_or_else(|| Shard::new(1, 1, total).expect("1/1 cuts any sweep"));
    match decode_rows(rows, sweep, &shard) {
        Ok(decoded) => {
            let jobs = shard.jobs(sweep);
            assert_eq!(decoded.len(), jobs.len());
            assert!(decoded.iter().zip(&jobs).all(|(r, j)| r.job == *j));
            let again = decode_rows(&encode_rows(&decoded), sweep, &shard).expect("round trip");
            assert_eq!(format!("{again:?}"), format!("{decoded:?}"));
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
});
