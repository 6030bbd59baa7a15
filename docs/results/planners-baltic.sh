#!/usr/bin/env bash
# Issue 3's check: one drone, budget 15, 20 seeds per Baltic field, quartiles and
# extrema; POMCPOW vs random walk vs lawnmower. Prints one CSV row per run.
# Usage: bash docs/results/planners-baltic.sh > docs/results/planners-baltic.csv
set -euo pipefail
cd "$(dirname "$0")/../.."
Q=${QIPP:-target/release/qipp}
SEEDS=${SEEDS:-20}
echo "field,quantiles,planner,seed,rmse"
for day in 14 15 16 17; do
  f=../shared/data/baltic-chl/chl-2021-04-$day.npy
  for q in quartiles extrema; do
    for p in pomcpow random lawnmower; do
      for s in $(seq 1 "$SEEDS"); do
        r=$("$Q" run --dataset "$f" --robots 1 --budget 15 --quantiles $q --planner $p --seed "$s" | cut -d, -f2)
        echo "$day,$q,$p,$s,$r"
      done
    done
  done
done
