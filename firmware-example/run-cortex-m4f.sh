#!/usr/bin/env bash
# The same firmware, unchanged, on a Cortex-M4F (single-precision FPU only: every f64
# operation is a software call): built for target-cpu=cortex-m4 into target/cortex-m4f
# and run on QEMU's mps2-an386 (AN386: a Cortex-M4 with the mps2 memory map, so the
# same memory-qemu.x links). Arguments go to `cargo run` (e.g. --release).
set -euo pipefail
cd "$(dirname "$0")"
export RUSTFLAGS="-C target-cpu=cortex-m4 -C link-arg=-Tlink.x -C link-arg=-Tdefmt.x -C link-arg=--nmagic"
export QIPP_QEMU_MACHINE=mps2-an386 QIPP_QEMU_CPU=cortex-m4
exec cargo run --target-dir target/cortex-m4f "$@"
