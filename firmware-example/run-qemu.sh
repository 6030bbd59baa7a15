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
# The key page (README: Provisioning the mission key): QIPP_KEY_PAGE names the file
# (`qipp key-page` makes one); unset, the fixture's test key page that build.rs put
# beside the ELF; empty, none (the firmware then refuses to fly). QEMU's loader writes
# it into the KEYPAGE flash sector of memory-*.x, as a programmer would.
page="${QIPP_KEY_PAGE-$(dirname "$elf")/keypage-fixture.bin}"
loader=()
if [ -n "$page" ]; then
  [ -f "$page" ] || { echo "run-qemu.sh: key page $page not found (make one: qipp key-page --out FILE)" >&2; exit 2; }
  case "${QIPP_QEMU_MACHINE:-mps2-an500}" in
    netduinoplus2) page_at=0x080E0000 ;;
    *) page_at=0x001E0000 ;;
  esac
  loader=(-device "loader,file=$page,addr=$page_at,force-raw=on")
fi
set -o pipefail
timeout --foreground "$timeout_s" \
  qemu-system-arm -machine "${QIPP_QEMU_MACHINE:-mps2-an500}" -cpu "${QIPP_QEMU_CPU:-cortex-m7}" \
    -display none -monitor none -serial none -nodefaults \
    -icount shift=0,align=off,sleep=off \
    -chardev stdio,id=semihosting,signal=off \
    -semihosting-config enable=on,target=native,chardev=semihosting \
    -kernel "$elf" "${loader[@]}" </dev/null \
  | defmt-print -e "$elf" ${QIPP_DEFMT_PRINT_ARGS:-}
