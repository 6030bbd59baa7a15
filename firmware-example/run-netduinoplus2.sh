#!/usr/bin/env bash
# The same firmware, unchanged in its mission code, on an STM32F405 (Cortex-M4F, single-
# precision FPU only) with its memory map: QEMU's netduinoplus2. Built for
# target-cpu=cortex-m4 with feature `ccm` (the planner's tree in the 64 KiB core-coupled
# RAM, the drone and the stack in the 128 KiB SRAM; memory-netduinoplus2.x) into
# target/netduinoplus2. Arguments go to `cargo run` (e.g. --release).
set -euo pipefail
cd "$(dirname "$0")"
export RUSTFLAGS="-C target-cpu=cortex-m4 -C link-arg=-Tlink.x -C link-arg=-Tdefmt.x -C link-arg=--nmagic"
export QIPP_MEMORY_X=memory-netduinoplus2.x
export QIPP_QEMU_MACHINE=netduinoplus2 QIPP_QEMU_CPU=cortex-m4
exec cargo run --target-dir target/netduinoplus2 --features ccm "$@"
