#!/usr/bin/env bash
# Runs each fuzz target for a bounded time with libFuzzer on the stable toolchain
# (cargo-fuzz needs nightly, which this project's machines cannot fetch): the same
# SanitizerCoverage instrumentation cargo-fuzz enables, through RUSTFLAGS.
# Usage: bash fuzz/run.sh [SECONDS per target, default 60] [TARGET...] (default: all five);
# 600 is the 10-minute campaign. Measured on a shared 2-core machine, 600 s each:
# frame_decode 361.8 M runs, drone_receive 34.5 M, log_recover 74.1 M, dataset_decode
# 10.9 M, no crash. To keep what a campaign found (the committed min-* files), from fuzz/:
#   B=target-fuzz/$(rustc -vV | sed -n 's/^host: //p')/release; mkdir /tmp/m
#   $B/frame_decode -merge=1 /tmp/m corpus/frame_decode; for f in /tmp/m/*; do
#     cp "$f" corpus/frame_decode/min-$(basename "$f"); done
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-60}
shift $(( $# > 0 ? 1 : 0 ))
targets=${*:-frame_decode drone_receive log_recover dataset_decode journal_read}
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
 -Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
 -Cllvm-args=-sanitizer-coverage-trace-compares -Cdebug-assertions -Coverflow-checks"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target-fuzz}
# An explicit --target keeps RUSTFLAGS off build scripts and proc macros.
host=$(rustc -vV | sed -n 's/^host: //p')
cargo build --release --bins --target "$host"
for t in $targets; do
  mkdir -p "corpus/$t"
  [ "$t" = drone_receive ] && cp -n corpus/frame_decode/* corpus/drone_receive/ 2>/dev/null || true
  echo "== $t for ${secs}s"
  log="$CARGO_TARGET_DIR/$t.log"
  status=0
  "$CARGO_TARGET_DIR/$host/release/$t" -max_total_time="$secs" -print_final_stats=1 "corpus/$t" >"$log" 2>&1 || status=$?
  grep -E "stat::number_of_executed_units|Done|ERROR|panicked" "$log" || true
  if [ "$status" -ne 0 ]; then
    echo "fuzz/run.sh: $t failed (exit $status); the input is in fuzz/crash-*; log: $log" >&2
    failed=1
  fi
done
exit "${failed:-0}"
