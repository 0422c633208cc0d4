#!/usr/bin/env bash
# Installs what the build and the tests need beyond the Rust toolchain that
# rust-toolchain.toml pins: the Cortex-M4F target, and the Debian packages listed below.
# Idempotent: installs only what is missing.
set -euo pipefail

# Debian packages the tests need (tools called by tests, C libraries of -sys crates).
# libclang-dev: iceoryx2's POSIX layer runs bindgen at build time.
# qemu-system-arm, binutils-arm-none-eabi: the Cortex-M4F firmware runs under QEMU in the tests.
APT_PACKAGES=(libclang-dev qemu-system-arm binutils-arm-none-eabi)

cd "$(dirname "$0")/.."

# rustup installs the pinned toolchain on first use but not a target missing from an
# already installed toolchain.
if ! rustup target list --installed | grep -qx thumbv7em-none-eabihf; then
    rustup target add thumbv7em-none-eabihf
fi

missing=()
for p in "${APT_PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    sudo=""
    if [ "$(id -u)" != 0 ]; then
        command -v sudo >/dev/null || { echo "setup: need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
        sudo=sudo
    fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
fi
