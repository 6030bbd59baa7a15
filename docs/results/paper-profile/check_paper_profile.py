#!/usr/bin/env python3
"""Does the f32 `--profile paper` change the committed Baltic results?

The paper capacity profile computes the GP / objective hot loops in f32 instead of
f64. This script flies, with a given `qipp` binary,

* every bounded mission of docs/results/reference-compare-80.json.gz (4 Baltic days x
  {quartiles, extrema} x seeds 0-79, one drone, budget 15, the `run` defaults that
  `compare-reference` also uses) with `--profile paper`, and pairs each RMSE with the
  stored exact-reference RMSE and with the stored (f64, host) bounded RMSE;
* every POMCPOW row of docs/results/planners-baltic.csv (4 days x 2 quantile sets x
  seeds 1-20; the same missions as the bounded runs of seeds 1-20 above) with
  `--profile paper`, and redoes the one-sided POMCPOW-vs-random and
  POMCPOW-vs-lawnmower tests with the stored random / lawnmower RMSEs.

Sanity checks, flown first: with `--profile host` every stored bounded RMSE of
reference-compare-80 and every stored random / lawnmower RMSE of planners-baltic.csv
must come out bit for bit (otherwise the settings do not match and the script stops).
Also flown: random and lawnmower with `--profile paper`, to show whether the stored
baselines stand for the paper profile too.

Every flight is cached in the runs CSV (key: field, quantiles, planner, seed,
profile), so a re-run only flies what is missing. All tests are scipy's
`wilcoxon(x, y, alternative="greater")` on x - y (zero differences dropped, scipy's
default `zero_method="wilcox"`).

    python3 check_paper_profile.py [--qipp /tmp/qipp-f32] [--jobs 2] [--seeds 80]

Writes paper-profile-runs.csv and paper-profile-check.md in --out-dir.
"""
from __future__ import annotations

import argparse
import csv
import gzip
import json
import os
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import scipy
from scipy.stats import wilcoxon

DAYS = ["14", "15", "16", "17"]
QSETS = ["quartiles", "extrema"]
RUN_FIELDS = ["field", "quantiles", "planner", "seed", "profile", "rmse", "seconds", "command"]


# ----------------------------------------------------------------------------- flying

def field_file(day: str) -> str:
    return f"chl-2021-04-{day}.npy"


def command(qipp: str, data_dir: Path, day: str, q: str, planner: str, seed: int,
            profile: str, out: str | None) -> list[str]:
    """The exact `qipp run` argv of one mission (the settings of docs/results)."""
    argv = [qipp, "run", "--dataset", str(data_dir / field_file(day)),
            "--robots", "1", "--budget", "15", "--quantiles", q,
            "--planner", planner, "--seed", str(seed), "--profile", profile,
            # The stored results were flown before the paper's image rule became the
            # default: they image the start cell too.
            "--start-image"]
    if out is not None:
        argv += ["--out", out]
    return argv


def fly(qipp: str, data_dir: Path, key: tuple) -> dict:
    day, q, planner, seed, profile = key
    with tempfile.TemporaryDirectory(prefix="qipp-run-") as tmp:
        out = os.path.join(tmp, "RUN.json")
        argv = command(qipp, data_dir, day, q, planner, seed, profile, out)
        t0 = time.monotonic()
        p = subprocess.run(argv, capture_output=True, text=True)
        secs = time.monotonic() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{shlex.join(argv)} failed ({p.returncode}): {p.stderr.strip()}")
        rmse = json.load(open(out))["rmse"]
    printed = float(p.stdout.strip().split(",")[1])
    if printed != rmse:
        raise RuntimeError(f"{shlex.join(argv)}: printed RMSE {printed!r} != RUN.json {rmse!r}")
    # The command recorded without the throw-away --out path.
    shown = shlex.join(command(qipp, data_dir, day, q, planner, seed, profile, None))
    return {"field": day, "quantiles": q, "planner": planner, "seed": seed,
            "profile": profile, "rmse": repr(rmse), "seconds": f"{secs:.3f}", "command": shown}


def row_key(r: dict) -> tuple:
    return (r["field"], r["quantiles"], r["planner"], int(r["seed"]), r["profile"])


class Cache:
    """The runs CSV: read at start, appended to after every flight, rewritten sorted."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: dict[tuple, dict] = {}
        if path.exists():
            with open(path, newline="") as f:
                for r in csv.DictReader(f):
                    self.rows[row_key(r)] = r
        self.lock = threading.Lock()

    def add(self, r: dict) -> None:
        with self.lock:
            new = not self.path.exists()
            with open(self.path, "a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=RUN_FIELDS)
                if new:
                    w.writeheader()
                w.writerow(r)
            self.rows[row_key(r)] = r

    def rmse(self, key: tuple) -> float:
        return float(self.rows[key]["rmse"])

    def rewrite_sorted(self) -> None:
        order = {"pomcpow": 0, "random": 1, "lawnmower": 2}
        rows = sorted(self.rows.values(), key=lambda r: (
            r["profile"] != "host", r["field"], QSETS.index(r["quantiles"]),
            order[r["planner"]], int(r["seed"])))
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=RUN_FIELDS)
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.path)


def fly_missing(cache: Cache, keys: list[tuple], qipp: str, data_dir: Path, jobs: int,
                label: str) -> float:
    todo = [k for k in dict.fromkeys(keys) if k not in cache.rows]
    t0 = time.monotonic()
    if todo:
        print(f"{label}: flying {len(todo)} of {len(set(keys))} missions on {jobs} processes",
              file=sys.stderr)
        with ThreadPoolExecutor(max_workers=jobs) as ex:
            futs = [ex.submit(fly, qipp, data_dir, k) for k in todo]
            for i, fut in enumerate(as_completed(futs), 1):
                cache.add(fut.result())
                if i % 100 == 0 or i == len(todo):
                    print(f"  {i}/{len(todo)} ({time.monotonic() - t0:.0f} s)", file=sys.stderr)
    else:
        print(f"{label}: all {len(set(keys))} missions cached", file=sys.stderr)
    return time.monotonic() - t0


# ----------------------------------------------------------------------------- stats

def p_greater(x, y) -> float:
    """One-sided Wilcoxon signed-rank p for 'x - y is shifted above 0'; nan if x == y."""
    d = np.asarray(x) - np.asarray(y)
    if not np.any(d != 0):
        return float("nan")
    return float(wilcoxon(x, y, alternative="greater").pvalue)


def holm(ps: list[float]) -> list[float]:
    """Holm step-down adjusted p-values (nan entries left out of the family)."""
    idx = [i for i, p in enumerate(ps) if not np.isnan(p)]
    m = len(idx)
    adj = [float("nan")] * len(ps)
    running = 0.0
    for rank, i in enumerate(sorted(idx, key=lambda i: ps[i])):
        running = max(running, min(1.0, (m - rank) * ps[i]))
        adj[i] = running
    return adj


def fp(p: float) -> str:
    return "n/a (all equal)" if np.isnan(p) else f"{p:.3g}"


def med(x) -> str:
    return f"{np.median(x):.4f}"


# ----------------------------------------------------------------------------- main

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--qipp", default="/tmp/qipp-f32", help="the qipp binary to fly")
    ap.add_argument("--data-dir", type=Path, default=Path("/work/shared/data/baltic-chl"))
    ap.add_argument("--results-dir", type=Path, default=Path("/work/main/docs/results"))
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).resolve().parent)
    ap.add_argument("--jobs", type=int, default=2, help="missions flown at once (at most 2)")
    ap.add_argument("--built-from", default="", help="what the binary was built from, for the report")
    ap.add_argument("--seeds", type=int, default=80,
                    help="reference rule: seeds 0..SEEDS-1 of each group (80 = all)")
    a = ap.parse_args()
    jobs = max(1, min(a.jobs, 2))
    a.out_dir.mkdir(parents=True, exist_ok=True)
    runs_csv = a.out_dir / "paper-profile-runs.csv"
    report = a.out_dir / "paper-profile-check.md"
    t_start = time.monotonic()

    # Stored results.
    ref = json.load(gzip.open(a.results_dir / "reference-compare-80.json.gz"))
    stored_bounded, stored_ref = {}, {}
    for r in ref["runs"]:
        day = r["field"].removeprefix("chl-2021-04-").removesuffix(".npy")
        k = (day, r["quantiles"], int(r["seed"]))
        stored_bounded[k] = r["bounded"]["rmse"]
        stored_ref[k] = r["reference"]["rmse"]
    planners = {}
    with open(a.results_dir / "planners-baltic.csv", newline="") as f:
        for r in csv.DictReader(f):
            planners[(r["field"], r["quantiles"], r["planner"], int(r["seed"]))] = float(r["rmse"])
    ref_seeds = sorted({k[2] for k in stored_bounded})[: a.seeds]
    pl_seeds = sorted({k[3] for k in planners})
    assert len(stored_bounded) == 640 and len(planners) == 480, (len(stored_bounded), len(planners))

    cache = Cache(runs_csv)
    times = {}

    # 0. Sanity: host must reproduce the stored numbers bit for bit.
    host_keys = [(d, q, "pomcpow", s, "host") for d in DAYS for q in QSETS for s in ref_seeds]
    host_keys += [(d, q, p, s, "host") for d in DAYS for q in QSETS
                  for p in ["random", "lawnmower"] for s in pl_seeds]
    times["host check"] = fly_missing(cache, host_keys, a.qipp, a.data_dir, jobs, "host check")
    bad = []
    for k in host_keys:
        d, q, p, s, _ = k
        want = stored_bounded[(d, q, s)] if p == "pomcpow" else planners[(d, q, p, s)]
        if cache.rmse(k) != want:
            bad.append((k, cache.rmse(k), want))
    pom_vs_ref = sum(planners[(d, q, "pomcpow", s)] == stored_bounded[(d, q, s)]
                     for d in DAYS for q in QSETS for s in pl_seeds)
    if bad:
        cache.rewrite_sorted()
        for b in bad[:10]:
            print("host mismatch:", b, file=sys.stderr)
        print(f"{len(bad)} of {len(host_keys)} host runs do not reproduce the stored RMSE; "
              "fix the settings before reading anything else", file=sys.stderr)
        return 1

    # 1 + 2. The paper profile (POMCPOW seeds 1-20 are a subset of seeds 0-79), and the
    # baselines with the paper profile as a side check.
    paper_keys = [(d, q, "pomcpow", s, "paper") for d in DAYS for q in QSETS for s in ref_seeds]
    paper_keys += [(d, q, "pomcpow", s, "paper") for d in DAYS for q in QSETS for s in pl_seeds]
    times["paper POMCPOW"] = fly_missing(cache, paper_keys, a.qipp, a.data_dir, jobs, "paper")
    base_keys = [(d, q, p, s, "paper") for d in DAYS for q in QSETS
                 for p in ["random", "lawnmower"] for s in pl_seeds]
    times["paper baselines"] = fly_missing(cache, base_keys, a.qipp, a.data_dir, jobs,
                                           "paper baselines")
    cache.rewrite_sorted()

    P = lambda d, q, p, s: cache.rmse((d, q, p, s, "paper"))  # noqa: E731
    L = []  # report lines
    w = L.append
    w("# The f32 `--profile paper` against the committed Baltic results\n")
    built = f" ({a.built_from})" if a.built_from else ""
    w(f"Binary `{a.qipp}`{built}; scipy {scipy.__version__}, numpy {np.__version__}. "
      "One-sided Wilcoxon signed-rank tests, `scipy.stats.wilcoxon(x, y, "
      "alternative=\"greater\")` on x - y (zero differences dropped, scipy's default). "
      "Every mission: `qipp run --dataset DIR/chl-2021-04-DD.npy --robots 1 --budget 15 "
      "--quantiles Q --planner P --seed S --profile PROFILE --start-image` (all other "
      "flags at their defaults; `--start-image` because the stored results were flown "
      "before the paper's image rule became the default).\n")
    w("## Sanity check\n")
    w(f"With `--profile host`, all {len(host_keys)} re-flown missions reproduce the stored "
      f"RMSE bit for bit: the {len(ref_seeds) * 8} bounded runs of reference-compare-80 "
      f"(seeds {ref_seeds[0]}-{ref_seeds[-1]}) and the {len(host_keys) - len(ref_seeds) * 8} "
      "random / lawnmower runs of planners-baltic.csv. The 160 POMCPOW rows of "
      f"planners-baltic.csv are the bounded runs of seeds 1-20 ({pom_vs_ref}/160 identical), "
      "so task 2's paper runs are a subset of task 1's.\n")

    # ---- Task 1
    w(f"## 1. Reference rule, paper profile (seeds {ref_seeds[0]}-{ref_seeds[-1]})\n")
    w("p(paper worse) tests paper - reference > 0; the stored host column is the "
      "committed result (stored bounded vs stored reference) for comparison.\n")
    w("| field | Q | n | median paper | median reference | median host (stored) | "
      "p(paper worse than reference) | Holm | p(host worse than reference), stored |")
    w("|---|---|---|---|---|---|---|---|---|")
    rows, all_p, all_r, all_h = [], [], [], []
    for d in DAYS:
        for q in QSETS:
            pp = [P(d, q, "pomcpow", s) for s in ref_seeds]
            rr = [stored_ref[(d, q, s)] for s in ref_seeds]
            hh = [stored_bounded[(d, q, s)] for s in ref_seeds]
            all_p += pp; all_r += rr; all_h += hh
            rows.append((d, q, pp, rr, hh, p_greater(pp, rr), p_greater(hh, rr)))
    adj = holm([r[5] for r in rows])
    for (d, q, pp, rr, hh, p, ph), ad in zip(rows, adj):
        w(f"| {field_file(d)} | {q} | {len(pp)} | {med(pp)} | {med(rr)} | {med(hh)} | "
          f"{fp(p)} | {fp(ad)} | {fp(ph)} |")
    p_all, ph_all = p_greater(all_p, all_r), p_greater(all_h, all_r)
    w(f"| all | | {len(all_p)} | {med(all_p)} | {med(all_r)} | {med(all_h)} | {fp(p_all)} | | "
      f"{fp(ph_all)} |\n")
    ok = p_all > 0.05 and all(x > 0.05 for x in adj)
    w("Rule (p > 0.05 pooled and in every group after Holm): paper bounded "
      + ("**not significantly worse** than the reference.\n" if ok
         else "**SIGNIFICANTLY WORSE** than the reference.\n"))

    w("### Paper vs host (stored f64 bounded), same missions\n")
    w("| field | Q | n | identical | median abs diff | max abs diff | median diff (paper - host) "
      "| p(paper worse than host) | p(host worse than paper) |")
    w("|---|---|---|---|---|---|---|---|---|")
    for d, q, pp, rr, hh, _, _ in rows + [("all", "", all_p, all_r, all_h, 0, 0)]:
        diff = np.asarray(pp) - np.asarray(hh)
        name = field_file(d) if d != "all" else "all"
        w(f"| {name} | {q} | {len(pp)} | {int(np.sum(diff == 0))} | "
          f"{np.median(np.abs(diff)):.4f} | {np.max(np.abs(diff)):.4f} | {np.median(diff):+.4f} | "
          f"{fp(p_greater(pp, hh))} | {fp(p_greater(hh, pp))} |")
    w("")

    # ---- Task 2
    w("## 2. Planner quality, paper profile (planners-baltic.csv settings, seeds "
      f"{pl_seeds[0]}-{pl_seeds[-1]})\n")

    def sel(fn, days, qs):
        return [fn(d, q, s) for d in days for q in qs for s in pl_seeds]

    pap = lambda d, q, s: P(d, q, "pomcpow", s)  # noqa: E731
    hos = lambda d, q, s: planners[(d, q, "pomcpow", s)]  # noqa: E731
    ran = lambda d, q, s: planners[(d, q, "random", s)]  # noqa: E731
    law = lambda d, q, s: planners[(d, q, "lawnmower", s)]  # noqa: E731
    scopes = [("all", DAYS, QSETS)] + [(q, DAYS, [q]) for q in QSETS]

    w("### Paper POMCPOW vs stored host POMCPOW\n")
    w("| scope | n | identical | median paper | median host | median abs diff | "
      "p(paper worse than host) | p(host worse than paper) |")
    w("|---|---|---|---|---|---|---|---|")
    for name, ds, qs in scopes:
        x, h = sel(pap, ds, qs), sel(hos, ds, qs)
        diff = np.asarray(x) - np.asarray(h)
        w(f"| {name} | {len(x)} | {int(np.sum(diff == 0))} | {med(x)} | {med(h)} | "
          f"{np.median(np.abs(diff)):.4f} | {fp(p_greater(x, h))} | {fp(p_greater(h, x))} |")
    w("")

    w("### POMCPOW vs random and lawnmower (stored baselines)\n")
    w("p tests 'POMCPOW lower': baseline - POMCPOW > 0, as summarise-planners.py.\n")
    w("| scope | n | median POMCPOW paper | median POMCPOW host | median random | "
      "median lawnmower | p(< random) paper | p(< random) host | p(< lawnmower) paper | "
      "p(< lawnmower) host |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    per_field = [(f"2021-04-{d} {q}", [d], [q]) for d in DAYS for q in QSETS]
    for name, ds, qs in scopes + per_field:
        x, h, r, lm = sel(pap, ds, qs), sel(hos, ds, qs), sel(ran, ds, qs), sel(law, ds, qs)
        w(f"| {name} | {len(x)} | {med(x)} | {med(h)} | {med(r)} | {med(lm)} | "
          f"{fp(p_greater(r, x))} | {fp(p_greater(r, h))} | {fp(p_greater(lm, x))} | "
          f"{fp(p_greater(lm, h))} |")
    w("")
    same_base = sum(P(d, q, p, s) == planners[(d, q, p, s)] for d in DAYS for q in QSETS
                    for p in ["random", "lawnmower"] for s in pl_seeds)
    w(f"Side check: random and lawnmower flown with `--profile paper` give the stored (host) "
      f"RMSE in {same_base} of {len(base_keys)} missions"
      + (", so the stored baselines stand for the paper profile.\n" if same_base == len(base_keys)
         else "; the tests above use the stored (host) baselines as asked.\n"))

    total = time.monotonic() - t_start
    w("## Wall time\n")
    w("| step | seconds (flown this invocation; 0 when cached) |")
    w("|---|---|")
    for k, v in times.items():
        w(f"| {k} | {v:.1f} |")
    w(f"| total script | {total:.1f} |\n")
    flown = [float(r["seconds"]) for r in cache.rows.values()]
    w(f"{len(flown)} missions in the runs CSV, {sum(flown):.0f} s of mission time in all "
      f"(median {np.median(flown):.2f} s per mission), {jobs} at once.\n")
    report.write_text("\n".join(L))
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    sys.exit(main())
