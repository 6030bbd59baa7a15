#!/usr/bin/env python3
"""Deferred rewards against the committed (eager) Baltic results.

POMCPOW with `defer_rewards` computes a generated particle's reward only when a
simulation uses it; the rewards used are the same, but the UCB normalisation sees only
those, so searches change. This script flies, with a given `qipp` binary (defaults:
rewards deferred), one drone, budget 15, 4 Baltic days x {quartiles, extrema} x seeds
0-79 (the missions of docs/results/reference-compare-80.json.gz, whose bounded runs
are the eager POMCPOW of the same seeds), with `--profile host` and `--profile paper`,
and also random and lawnmower with seeds 1-20 (planners-baltic.csv's baselines, which
never search: they must come out as stored, bit for bit; the script stops otherwise).

Tests, scipy's one-sided `wilcoxon(x, y, alternative="greater")` on x - y:
* deferred vs eager POMCPOW (stored bounded runs), per group, Holm-adjusted, and
  pooled: is the deferred planner worse?
* deferred POMCPOW vs the stored random and lawnmower baselines (seeds 1-20).

    python3 check_deferred_rewards.py [--qipp target/release/qipp] [--jobs 2]

Writes deferred-rewards-runs.csv (every flight, cached: a re-run flies only what is
missing) and deferred-rewards-check.md beside this script.
"""
from __future__ import annotations

import argparse
import csv
import gzip
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "paper-profile"))
# The flying, caching and test helpers of the paper-profile check.
from check_paper_profile import (  # noqa: E402
    DAYS, QSETS, Cache, field_file, fly_missing, fp, holm, med, p_greater)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--qipp", default="target/release/qipp", help="the qipp binary to fly")
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/baltic-chl"))
    ap.add_argument("--results-dir", type=Path, default=HERE.parent)
    ap.add_argument("--jobs", type=int, default=2, help="missions flown at once (at most 2)")
    a = ap.parse_args()
    jobs = max(1, min(a.jobs, 2))
    if not (a.data_dir / field_file(DAYS[0])).exists():
        print(f"{a.data_dir}: the Baltic fields are not there (see ../shared)", file=sys.stderr)
        return 2
    ref = json.load(gzip.open(a.results_dir / "reference-compare-80.json.gz"))
    eager = {}
    for r in ref["runs"]:
        day = r["field"].removeprefix("chl-2021-04-").removesuffix(".npy")
        eager[(day, r["quantiles"], int(r["seed"]))] = r["bounded"]["rmse"]
    planners = {}
    with open(a.results_dir / "planners-baltic.csv", newline="") as f:
        for r in csv.DictReader(f):
            planners[(r["field"], r["quantiles"], r["planner"], int(r["seed"]))] = float(r["rmse"])
    seeds = sorted({k[2] for k in eager})
    pl_seeds = sorted({k[3] for k in planners})
    assert len(eager) == 640 and len(planners) == 480, (len(eager), len(planners))

    cache = Cache(HERE / "deferred-rewards-runs.csv")
    t0 = time.monotonic()
    base_keys = [(d, q, p, s, "host") for d in DAYS for q in QSETS
                 for p in ["random", "lawnmower"] for s in pl_seeds]
    fly_missing(cache, base_keys, a.qipp, a.data_dir, jobs, "baselines")
    bad = [k for k in base_keys if cache.rmse(k) != planners[k[:4]]]
    if bad:
        cache.rewrite_sorted()
        print(f"{len(bad)} baseline runs differ from planners-baltic.csv (e.g. {bad[0]}): "
              "the settings do not match", file=sys.stderr)
        return 1
    for profile in ["host", "paper"]:
        keys = [(d, q, "pomcpow", s, profile) for d in DAYS for q in QSETS for s in seeds]
        fly_missing(cache, keys, a.qipp, a.data_dir, jobs, f"POMCPOW {profile}")
    cache.rewrite_sorted()
    minutes = (time.monotonic() - t0) / 60

    L = []
    w = L.append
    w("# Deferred rewards against the committed (eager) Baltic results\n")
    w(f"Binary `{a.qipp}` (rewards deferred, the default); scipy {scipy.__version__}, "
      f"numpy {np.__version__}. Every mission: `qipp run --dataset DIR/chl-2021-04-DD.npy "
      "--robots 1 --budget 15 --quantiles Q --planner P --seed S --profile PROFILE`. "
      "Eager = the bounded runs of reference-compare-80.json.gz (host profile, made "
      "before deferred rewards). One-sided Wilcoxon signed-rank tests on x - y (zero "
      "differences dropped).\n")
    w(f"Sanity: the {len(base_keys)} random / lawnmower runs (no search) reproduce "
      "planners-baltic.csv bit for bit.\n")
    w("## Deferred vs eager POMCPOW (seeds 0-79)\n")
    w("| profile | field | Q | n | identical | median deferred | median eager | "
      "p(deferred worse) | Holm | p(eager worse) |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    verdict = {}
    for profile in ["host", "paper"]:
        rows, xs, es = [], [], []
        for d in DAYS:
            for q in QSETS:
                x = [cache.rmse((d, q, "pomcpow", s, profile)) for s in seeds]
                e = [eager[(d, q, s)] for s in seeds]
                xs += x
                es += e
                rows.append((d, q, x, e, p_greater(x, e), p_greater(e, x)))
        adj = holm([r[4] for r in rows])
        for (d, q, x, e, p, pe), ad in zip(rows, adj):
            same = int(np.sum(np.asarray(x) == np.asarray(e)))
            w(f"| {profile} | {field_file(d)} | {q} | {len(x)} | {same} | {med(x)} | {med(e)} | "
              f"{fp(p)} | {fp(ad)} | {fp(pe)} |")
        p_all = p_greater(xs, es)
        same = int(np.sum(np.asarray(xs) == np.asarray(es)))
        w(f"| {profile} | all | | {len(xs)} | {same} | {med(xs)} | {med(es)} | {fp(p_all)} | | "
          f"{fp(p_greater(es, xs))} |")
        verdict[profile] = p_all > 0.05 and all(np.isnan(v) or v > 0.05 for v in adj)
    w("")
    for profile, ok in verdict.items():
        w(f"- {profile}: deferred " + ("**not significantly worse** than eager (pooled and "
          "every group after Holm, p > 0.05)." if ok else "**SIGNIFICANTLY WORSE** than eager."))
    w("")
    w("## Deferred POMCPOW vs the stored baselines (seeds 1-20)\n")
    w("p tests 'POMCPOW lower': baseline - POMCPOW > 0.\n")
    w("| profile | scope | n | median POMCPOW | median random | median lawnmower | "
      "p(< random) | p(< lawnmower) |")
    w("|---|---|---|---|---|---|---|---|")
    for profile in ["host", "paper"]:
        for name, qs in [("all", QSETS)] + [(q, [q]) for q in QSETS]:
            pts = [(d, q, s) for d in DAYS for q in qs for s in pl_seeds]
            x = [cache.rmse((d, q, "pomcpow", s, profile)) for d, q, s in pts]
            rr = [planners[(d, q, "random", s)] for d, q, s in pts]
            ll = [planners[(d, q, "lawnmower", s)] for d, q, s in pts]
            w(f"| {profile} | {name} | {len(x)} | {med(x)} | {med(rr)} | {med(ll)} | "
              f"{fp(p_greater(rr, x))} | {fp(p_greater(ll, x))} |")
    w("")
    w(f"Flown in {minutes:.1f} min ({jobs} at once; 0 for what was cached).")
    (HERE / "deferred-rewards-check.md").write_text("\n".join(L) + "\n")
    print("\n".join(L))
    return 0 if all(verdict.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
