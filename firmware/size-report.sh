#!/usr/bin/env bash
# The firmware's footprint and per-step figures (docs/PORTING.md): section sizes of both
# programs, the flash of the step and its math, code by crate, and the self-test's figures.
set -euo pipefail
cd "$(dirname "$0")"
cargo build --release -q
dir=${CARGO_TARGET_DIR:-target}/thumbv7em-none-eabihf/release
for elf in "$dir/pil" "$dir/rehearsal"; do
    echo "== sections of $(basename "$elf") ($elf)"
    arm-none-eabi-size -A "$elf" | awk '$1 ~ /^\.(vector_table|text|rodata|data|bss|uninit)$/ {printf "%-14s %8d bytes\n", $1, $2}'
done
# In the self-test the step is a function of its own (in `pil` it is inlined into the link code).
echo "== the step and its math in the rehearsal image (symbols, bytes)"
arm-none-eabi-nm -S --size-sort -C "$dir/rehearsal" | python3 -c '
import re, sys
total = 0
for line in sys.stdin:
    parts = line.split(None, 3)
    if len(parts) < 4 or parts[2] not in "tT":
        continue
    name = parts[3].strip()
    # The core and its sin/cos, not their error formatting (Debug/Display, used only to print).
    if re.search(r"^<?(controller|trig)::|as controller::|Ticked", name) and not re.search(r"fmt", name):
        n = int(parts[1], 16)
        total += n
        print(f"{n:6d}  {name}")
print(f"{total:6d}  total: step code plus its math")
'
echo "== code and constants by crate in the pil image (symbols, bytes)"
arm-none-eabi-nm -S --size-sort -C "$dir/pil" | python3 -c '
import re, sys
rules = [("controller (core) + trig", r"controller::|trig::|Ticked"), ("pil (link protocol, postcard, crc, cobs)", r"pil::|postcard|serde|crc|cobs|heapless"),
         ("firmware (board, loop)", r"^(firmware|pil)::|__cortex_m_rt|SysTick|uart0"),
         ("core::fmt (printing)", r"core::fmt|flt2dec|core::str|core::unicode|char>::escape"),
         ("compiler_builtins", r"compiler_builtins|__aeabi")]
sums = {}
for line in sys.stdin:
    parts = line.split(None, 3)
    if len(parts) < 4 or parts[2] not in "tTrR":
        continue
    crate = next((c for c, pat in rules if re.search(pat, parts[3])), "other")
    sums[crate] = sums.get(crate, 0) + int(parts[1], 16)
for c, n in sorted(sums.items(), key=lambda kv: -kv[1]):
    print(f"{c:<42} {n:8d}")
'
echo "== self-test (cargo run --release)"
cargo run --release -q 2>/dev/null | tr -d '\r' | grep -E "instructions|stack|state|tracking|PASS|FAIL"
