//! Puts the board's memory map where cortex-m-rt's `link.x` finds it. The MPS2 boards have no
//! device crate: the firmware defines its interrupt vectors itself (`src/board/mps2.rs`)
//! and `device.x`, which cortex-m-rt's `device` feature includes, is empty; the STM32F407's
//! device crate brings its own.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let feature = |f: &str| env::var_os(format!("CARGO_FEATURE_{f}")).is_some();
    // The memory map's file: the SSE-based boards have their own, the other MPS2 boards share.
    // `device_crate`: the board's device crate brings cortex-m-rt its interrupts' device.x.
    let (memory, device_crate) = if feature("STM32F407") {
        ("stm32f407", true)
    } else if feature("MPS2_AN505") {
        ("mps2-an505", false)
    } else if feature("MPS3_AN547") {
        ("mps3-an547", false)
    } else if feature("MICROBIT") {
        ("microbit", false)
    } else if feature("VIRT") {
        ("virt", false)
    } else if feature("RP2040") {
        ("rp2040", true)
    } else {
        ("mps2", false)
    };
    let memory = format!("memory/{memory}.x");
    fs::copy(&memory, out.join("memory.x")).expect("the board's memory map copies");
    if !device_crate {
        fs::write(out.join("device.x"), "").expect("device.x writes");
    }
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={memory}");
    // The RISC-V cores are told apart by their target (stable `cfg(target_feature)` does not
    // name RISC-V's F): `riscv_f` on a target with the single-precision extension.
    println!("cargo:rustc-check-cfg=cfg(riscv_f)");
    let target = env::var("TARGET").expect("cargo sets TARGET");
    if target.starts_with("riscv32imafc") {
        println!("cargo:rustc-cfg=riscv_f");
    }
}
