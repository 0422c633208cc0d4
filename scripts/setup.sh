#!/usr/bin/env bash
# Installs what the project needs beyond the Rust toolchain that rust-toolchain.toml pins
# (rustup installs that toolchain, and the firmware targets it lists, on first use).
#
#   bash scripts/setup.sh           what building and running need: libclang (iceoryx2's bindgen)
#   bash scripts/setup.sh --tests   and what the tests need besides: QEMU and the ARM binutils
#                                   (the Cortex-M4F firmware runs under QEMU in the tests),
#                                   iproute2 and util-linux (the test hosts in network namespaces),
#                                   Slurm and munge (slurm-wlm, munge: scripts/slurm-demo.sh's
#                                   cluster on those hosts),
#                                   and .venv/ with the recording tests' Python clients (an MCAP
#                                   reader and a Foxglove WebSocket client, from PyPI:
#                                   scripts/requirements-tests.txt)
#
# Idempotent: installs only what is missing, with apt-get (as root, or through sudo).
set -euo pipefail

BUILD_PACKAGES=(libclang-dev)
TEST_PACKAGES=(qemu-system-arm qemu-system-misc binutils-arm-none-eabi iproute2 util-linux slurm-wlm munge)

cd "$(dirname "$0")/.."

wanted=("${BUILD_PACKAGES[@]}")
tests=false
for arg in "$@"; do
    case "$arg" in
        --tests) tests=true; wanted+=("${TEST_PACKAGES[@]}") ;;
        *) echo "setup: unknown argument \`$arg\` (expected --tests)" >&2; exit 2 ;;
    esac
done

# Debian's Python makes virtual environments only with its venv package (its `venv` module is
# there without it; `ensurepip`, which a new environment needs, is not).
if $tests && ! python3 -c 'import ensurepip' >/dev/null 2>&1; then
    wanted+=(python3-venv)
fi

if $tests; then
    # An already installed toolchain does not pick up a target added to rust-toolchain.toml.
    for target in thumbv7em-none-eabihf thumbv7m-none-eabi thumbv8m.main-none-eabihf thumbv6m-none-eabi \
        riscv32imac-unknown-none-elf riscv32imafc-unknown-none-elf; do
        rustup target list --installed | grep -qx "$target" || rustup target add "$target"
    done
fi

missing=()
for p in "${wanted[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    sudo=""
    if [ "$(id -u)" != 0 ]; then
        command -v sudo >/dev/null || { echo "setup: need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
        sudo=sudo
    fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

if $tests; then
    # Made again when the pinned requirements change (the stamp is a copy of the file it was
    # made from).
    if ! cmp -s scripts/requirements-tests.txt .venv/requirements-tests.txt 2>/dev/null; then
        rm -rf .venv
        python3 -m venv .venv
        .venv/bin/pip install -q --disable-pip-version-check -r scripts/requirements-tests.txt
        cp scripts/requirements-tests.txt .venv/requirements-tests.txt
    fi
fi
