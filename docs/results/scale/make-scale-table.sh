#!/usr/bin/env bash
# The scale table (README: Lakes larger than the paper's): lakes of 1, 4, 16 and 64
# times the paper's area, teams of 1, 4 and 16, POMCPOW against random and lawnmower,
# on St. Clair, synthetic-A and, beside a checkout that has them, two Baltic days.
# Usage: bash docs/results/scale/make-scale-table.sh  (SEEDS=10 JOBS=2 by default)
set -euo pipefail
cd "$(dirname "$0")/../../.."
Q=${QIPP:-target/release/qipp}
datasets=st-clair,synthetic-A
for day in 14 16; do
  f=../shared/data/baltic-chl/chl-2021-04-$day.npy
  if [ -f "$f" ]; then datasets="$datasets,$f"; fi
done
"$Q" scale --datasets "$datasets" --seeds "${SEEDS:-10}" --jobs "${JOBS:-2}" \
  --out docs/results/scale/scale-table.md --json docs/results/scale/scale-table.json

# The planning step on the STM32F405 (QEMU netduinoplus2, instructions), where QEMU and
# the thumb target are installed: `Drone<PaperLake>` flying each lake for 40 steps
# (firmware-example/src/bin/lake.rs, the lake set at build time by QIPP_LAKE_M).
if command -v qemu-system-arm >/dev/null && command -v defmt-print >/dev/null; then
  {
    echo
    echo "| workspace (m) | QEMU STM32F405: plan step median / max (instructions) | a move with a window move, max | window moves | SRAM static + peak stack (B) |"
    echo "| --- | --- | --- | --- | --- |"
    for w in 80x60 160x120 320x240 640x480; do
      log=$(cd firmware-example && QIPP_LAKE_M=$w ./run-netduinoplus2.sh --release --bin lake 2>/dev/null)
      t=$(grep "@timing" <<<"$log")
      m=$(grep "@memory" <<<"$log")
      med=$(sed -E 's/.*median ([0-9]+) max ([0-9]+); moves median [0-9]+ max ([0-9]+); window moves ([0-9]+).*/\1 \/ \2 | \3 | \4/' <<<"$t")
      ram=$(sed -E 's/.*static-ram ([0-9]+) \(ccm ([0-9]+)\), stack-peak ([0-9]+).*/\1 \2 \3/' <<<"$m")
      read -r st ccm sp <<<"$ram"
      echo "| ${w/x/ x } | $med | $((st - ccm)) + $sp = $((st - ccm + sp)) |"
    done
  } | tee -a docs/results/scale/scale-table.md
fi
