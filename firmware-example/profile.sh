#!/usr/bin/env bash
# Summarises the firmware's memory and timing profile against the targets
# (RAM <= 256 KiB, flash <= 256 KiB, <= 100 M instructions per planning step).
#
#   ./profile.sh            build, run the mission under QEMU, summarise its log
#   ./profile.sh LOG [ELF]  summarise a decoded log saved earlier (e.g. from CI)
#
# Memory comes from the firmware's own `@memory` line (linker symbols, stack painting)
# and, as a cross-check, from the ELF's section headers (llvm-size or size); the
# biggest symbols come from nm. Timing comes from the `@step` / `@timing` lines.
set -euo pipefail
cd "$(dirname "$0")"
elf_default="target/thumbv7em-none-eabihf/release/mission"

if [[ $# -ge 1 ]]; then
  log="$1"
  elf="${2:-$elf_default}"
else
  export CARGO_TARGET_DIR="$PWD/target"
  cargo build --release --bin mission
  log="target/mission.log"
  elf="$elf_default"
  ./run-qemu.sh "$elf" > "$log"
fi

grep -q '@done' "$log" || { echo "profile.sh: $log has no @done line: the mission did not finish" >&2; exit 1; }

# First tool of a list that exists.
pick() { for t in "$@"; do if command -v "$t" >/dev/null 2>&1; then echo "$t"; return; fi; done; }
sysroot_bin="$(rustc --print sysroot 2>/dev/null)/lib/rustlib/$(rustc -vV 2>/dev/null | sed -n 's/^host: //p')/bin"
size_tool="$(pick rust-size "$sysroot_bin/llvm-size" llvm-size arm-none-eabi-size size)"
nm_tool="$(pick rust-nm "$sysroot_bin/llvm-nm" llvm-nm arm-none-eabi-nm nm)"

awk -v KIB=1024 '
  function num(key,   i) { for (i = 1; i < NF; i++) if ($i == key) return $(i + 1) + 0; return -1 }
  function row(name, v, target) {
    printf "  %-40s %9d B %8.1f KiB", name, v, v / KIB
    if (target > 0) printf "   target %4d KiB: %s by %.1f KiB", target / KIB, (v <= target ? "within" : "OVER"), (v <= target ? target - v : v - target) / KIB
    printf "\n"
  }
  /@memory/ {
    gsub(/[(),]/, " ")
    flash = num("flash"); text = num("text"); rodata = num("rodata"); vec = num("vectors"); dimg = num("data-image")
    sram = num("static-ram"); data = num("data"); bss = num("bss"); uninit = num("uninit")
    stack = num("stack-peak"); reserved = num("of"); drone = num("drone")
  }
  /@drone-parts/ { tree = num("tree"); gp = num("gp"); obj = num("objective"); ipp = num("ipp"); mask = num("mask") }
  /@step/ { n++; c = num("plan"); steps[n] = c; sum += c; split($0, a, "@step "); split(a[2], b, ":"); ids[n] = b[1] }
  /@timing/ { median = num("median"); max = num("max"); unit = $NF }
  /@calibration/ { cal = $0; sub(/.*@calibration /, "", cal) }
  END {
    print "Memory"
    row("flash (vectors + text + rodata + .data)", flash, 256 * KIB)
    row("  .text", text, 0); row("  .rodata", rodata, 0); row("  vector table", vec, 0); row("  .data image", dimg, 0)
    row("static RAM (.data + .bss + .uninit)", sram, 0)
    row("  the Drone static", drone, 0)
    if (tree > 0) { row("    planner tree", tree, 0); row("    GP belief", gp, 0); row("    objective raster", obj, 0); row("    IPP problem (cell cache)", ipp, 0); row("    no-data mask", mask, 0) }
    row("peak stack (painted, of " reserved " B reserved)", stack, 0)
    row("RAM = static + peak stack", sram + stack, 256 * KIB)
    print ""
    print "Timing (" unit " per planning step; counter check: " cal ")"
    for (i = 1; i <= n; i++) printf "  step %2d: %12d\n", ids[i], steps[i]
    printf "  median %d, max %d, mean %.0f over %d steps; target 100000000: max %s by %.1f M\n", median, max, (n ? sum / n : 0), n, (max <= 100000000 ? "within" : "OVER"), (max <= 100000000 ? 100000000 - max : max - 100000000) / 1e6
  }' "$log"

if [[ -f "$elf" && -n "$size_tool" ]]; then
  echo
  echo "ELF sections ($size_tool -A $elf)"
  "$size_tool" -A "$elf" | awk '$1 ~ /^\.(vector_table|text|rodata|data|bss|uninit)$/ { printf "  %-14s %9d B\n", $1, $2 }'
fi
if [[ -f "$elf" && -n "$nm_tool" ]]; then
  echo
  echo "Largest symbols ($nm_tool; r = rodata in flash, b = bss in RAM, t = code)"
  "$nm_tool" -S --size-sort -C "$elf" 2>/dev/null | tail -6 | tac | while read -r _addr size kind name; do
    printf "  %9d B  %s  %s\n" "$((16#$size))" "$kind" "${name:0:90}"
  done
fi
