#!/usr/bin/env bash
# Cargo runner: boots the ELF on QEMU's mps2-an500 (Cortex-M7; QIPP_QEMU_MACHINE and
# QIPP_QEMU_CPU pick another board, e.g. mps2-an386 / cortex-m4) and decodes its defmt
# log with defmt-print. Exits with the firmware's semihosting exit status (0 success,
# 1 on a panic or HardFault); a firmware that never exits is killed after
# QIPP_QEMU_TIMEOUT seconds (default 600) with status 124.
#
# -icount shift=0: one guest instruction per nanosecond of virtual time, so the
# SysTick counter (25 MHz core clock) reads instructions / 40, deterministically.
# Semihosting output (the defmt frames) goes to a chardev on this script's stdout;
# QEMU's own messages go to stderr and never mix with the frames. QEMU's stdin is
# /dev/null: the stdio chardev needs a valid descriptor even where CI has none.
set -euo pipefail
elf="${1:?usage: run-qemu.sh ELF}"
timeout_s="${QIPP_QEMU_TIMEOUT:-600}"
for tool in qemu-system-arm defmt-print; do
  command -v "$tool" >/dev/null || { echo "run-qemu.sh: $tool not found (README.md: Prerequisites)" >&2; exit 127; }
done
set -o pipefail
timeout --foreground "$timeout_s" \
  qemu-system-arm -machine "${QIPP_QEMU_MACHINE:-mps2-an500}" -cpu "${QIPP_QEMU_CPU:-cortex-m7}" \
    -display none -monitor none -serial none -nodefaults \
    -icount shift=0,align=off,sleep=off \
    -chardev stdio,id=semihosting,signal=off \
    -semihosting-config enable=on,target=native,chardev=semihosting \
    -kernel "$elf" </dev/null \
  | defmt-print -e "$elf" ${QIPP_DEFMT_PRINT_ARGS:-}
