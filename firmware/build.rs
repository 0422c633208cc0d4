//! Puts the board's memory map where cortex-m-rt's `link.x` finds it. The MPS2 boards have no
//! device crate: the firmware defines its interrupt vectors itself (`src/board/mps2.rs`)
//! and `device.x`, which cortex-m-rt's `device` feature includes, is empty; the STM32F407's
//! device crate brings its own.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let board = if env::var_os("CARGO_FEATURE_STM32F407").is_some() {
        "stm32f407"
    } else {
        "mps2"
    };
    let memory = format!("memory/{board}.x");
    fs::copy(&memory, out.join("memory.x")).expect("the board's memory map copies");
    if board == "mps2" {
        fs::write(out.join("device.x"), "").expect("device.x writes");
    }
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={memory}");
}
