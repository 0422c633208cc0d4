//! Puts the STM32H743's memory map where cortex-m-rt's `link.x` finds it (the device crate
//! brings `device.x`, the interrupt vectors), and links with `link.x` unless a `.cargo/config.toml`
//! further up already does (see this folder's .cargo/config.toml).
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::copy("memory.x", out.join("memory.x")).expect("memory.x copies to OUT_DIR");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");

    // The flags cargo compiles the crate with (all configs' rustflags, joined), 0x1f-separated;
    // a change of them makes cargo run this script again.
    let rustflags = env::var("CARGO_ENCODED_RUSTFLAGS").unwrap_or_default();
    if !rustflags.split('\x1f').any(|f| f.ends_with("-Tlink.x")) {
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
    }
}
