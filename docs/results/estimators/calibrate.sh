#!/usr/bin/env bash
# The interval's inflation factors (qipp_core::estimate::inflation): 240 missions on the
# synthetic fields only (seeds 100-104, teams 1/4/8, four planners, both quantile sets),
# each written as RUN.json; calibrate.py prints, per estimator and for fewer / at least
# FEW_UNITS = 10 blocks, the 90 % quantile of |estimate - truth| / half-width of the
# Student-t block bootstrap. Run it with the
# factors set to 1 (the Student-t block interval) to refit them; with the committed
# factors it prints each group's coverage instead (about 0.90).
# Usage: bash docs/results/estimators/calibrate.sh OUTDIR
set -euo pipefail
cd "$(dirname "$0")/../../.."
Q=${QIPP:-target/release/qipp}
OUT=${1:?output folder}
mkdir -p "$OUT"
for f in synthetic-A synthetic-B; do for q in quartiles extrema; do for r in 1 4 8; do
  for p in pomcpow greedy random lawnmower; do for s in 100 101 102 103 104; do
    echo "$f $q $r $p $s"
  done; done
done; done; done | xargs -P 2 -L 1 sh -c "$Q"' run --dataset $0 --quantiles $1 --robots $2 --planner $3 --seed $4 --out '"$OUT"'/$0-$1-$2-$3-$4.json > /dev/null'
python3 docs/results/estimators/calibrate.py "$OUT"
