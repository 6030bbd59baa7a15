#!/usr/bin/env python3
"""Does the f32 `--profile paper` (the firmware's drone) estimate as well as f64?

Flies, with one `qipp` binary and its defaults (the paper's image rule, one drone,
budget 15), on the four Baltic days x {quartiles, extrema} x seeds 0..SEEDS-1:

* POMCPOW with `--profile host` (f64) and with `--profile paper` (f32);
* the exact reference (`--model exact`: a dense GP, a tree that never fills);
* the random walk and the seeded lawnmower (they do not plan: one run each).

and reports

1. the `compare-reference` rule for each profile: bounded not significantly worse than
   the exact reference (one-sided Wilcoxon, pooled and per group with Holm);
2. paper against host on the same missions (both one-sided tests, how many identical);
3. the planner against each baseline, per cell and pooled, for each profile.

Every flight is cached in the runs CSV (key: field, quantiles, planner, seed, profile;
`exact` is the reference), so a re-run only flies what is missing. All tests are
scipy's `wilcoxon(x, y, alternative="greater")` on x - y (zero differences dropped,
scipy's default `zero_method="wilcox"`).

    python3 check_paper_profile.py --qipp target/release/qipp [--jobs 2] [--seeds 80]

Writes paper-profile-runs.csv and paper-profile-check.md in --out-dir.
"""
from __future__ import annotations

import argparse
import csv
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
PLANNERS = ["pomcpow", "exact", "random", "lawnmower"]
RUN_FIELDS = ["field", "quantiles", "planner", "seed", "profile", "rmse", "seconds", "command"]


def field_file(day: str) -> str:
    return f"chl-2021-04-{day}.npy"


def command(qipp: str, data_dir: Path, key: tuple, out: str | None) -> list[str]:
    """The `qipp run` argv of one mission (defaults otherwise)."""
    day, q, planner, seed, profile = key
    argv = [qipp, "run", "--dataset", str(data_dir / field_file(day)),
            "--robots", "1", "--budget", "15", "--quantiles", q, "--seed", str(seed),
            "--profile", profile]
    argv += ["--model", "exact"] if planner == "exact" else ["--planner", planner]
    if out is not None:
        argv += ["--out", out]
    return argv


def fly(qipp: str, data_dir: Path, key: tuple) -> dict:
    day, q, planner, seed, profile = key
    with tempfile.TemporaryDirectory(prefix="qipp-run-") as tmp:
        out = os.path.join(tmp, "RUN.json")
        argv = command(qipp, data_dir, key, out)
        t0 = time.monotonic()
        p = subprocess.run(argv, capture_output=True, text=True)
        secs = time.monotonic() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{shlex.join(argv)} failed ({p.returncode}): {p.stderr.strip()}")
        rmse = json.load(open(out))["rmse"]
    shown = shlex.join(command(qipp, data_dir, key, None))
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
        rows = sorted(self.rows.values(), key=lambda r: (
            r["field"], QSETS.index(r["quantiles"]), PLANNERS.index(r["planner"]),
            r["profile"], int(r["seed"])))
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--qipp", default="target/release/qipp", help="the qipp binary to fly")
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/baltic-chl"))
    ap.add_argument("--out-dir", type=Path, default=Path(__file__).resolve().parent)
    ap.add_argument("--jobs", type=int, default=2, help="missions flown at once")
    ap.add_argument("--built-from", default="", help="what the binary was built from, for the report")
    ap.add_argument("--seeds", type=int, default=80, help="seeds 0..SEEDS-1 of each group")
    a = ap.parse_args()
    jobs = max(1, a.jobs)
    a.out_dir.mkdir(parents=True, exist_ok=True)
    runs_csv = a.out_dir / "paper-profile-runs.csv"
    report = a.out_dir / "paper-profile-check.md"
    t_start = time.monotonic()
    seeds = list(range(a.seeds))
    groups = [(d, q) for d in DAYS for q in QSETS]
    cache = Cache(runs_csv)
    times = {}
    keys = lambda planner, profile: [(d, q, planner, s, profile) for d, q in groups for s in seeds]  # noqa: E731
    times["POMCPOW host + paper"] = fly_missing(
        cache, keys("pomcpow", "host") + keys("pomcpow", "paper"), a.qipp, a.data_dir, jobs, "POMCPOW")
    times["baselines"] = fly_missing(
        cache, keys("random", "host") + keys("lawnmower", "host"), a.qipp, a.data_dir, jobs, "baselines")
    times["exact reference"] = fly_missing(
        cache, keys("exact", "host"), a.qipp, a.data_dir, jobs, "reference")
    cache.rewrite_sorted()

    R = lambda d, q, p, prof: [cache.rmse((d, q, p, s, prof)) for s in seeds]  # noqa: E731
    L = []
    w = L.append
    built = f" ({a.built_from})" if a.built_from else ""
    w("# The f32 `--profile paper` against f64 and the exact reference\n")
    w(f"Binary `{a.qipp}`{built}; scipy {scipy.__version__}, numpy {np.__version__}. "
      "Every mission: `qipp run --dataset DIR/chl-2021-04-DD.npy --robots 1 --budget 15 "
      "--quantiles Q --seed S --profile PROFILE` with `--planner P` or `--model exact` "
      f"(all other flags at their defaults: the paper's image rule), seeds 0-{a.seeds - 1}. "
      "One-sided Wilcoxon signed-rank tests, `scipy.stats.wilcoxon(x, y, "
      "alternative=\"greater\")` on x - y (zero differences dropped, scipy's default). "
      "Made by `check_paper_profile.py` beside this file; every run is in "
      "`paper-profile-runs.csv`.\n")

    w("## 1. The reference rule, per profile\n")
    w("p(worse) tests bounded - reference > 0. Rule: p > 0.05 pooled and in every group "
      "after Holm.\n")
    w("| field | Q | n | median paper | median host | median reference | p(paper worse) | Holm | p(host worse) | Holm |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    pp, ph = [], []
    for d, q in groups:
        pp.append(p_greater(R(d, q, "pomcpow", "paper"), R(d, q, "exact", "host")))
        ph.append(p_greater(R(d, q, "pomcpow", "host"), R(d, q, "exact", "host")))
    hp, hh = holm(pp), holm(ph)
    for i, (d, q) in enumerate(groups):
        w(f"| {field_file(d)} | {q} | {len(seeds)} | {med(R(d, q, 'pomcpow', 'paper'))} | "
          f"{med(R(d, q, 'pomcpow', 'host'))} | {med(R(d, q, 'exact', 'host'))} | "
          f"{fp(pp[i])} | {fp(hp[i])} | {fp(ph[i])} | {fp(hh[i])} |")
    allp = sum((R(d, q, "pomcpow", "paper") for d, q in groups), [])
    allh = sum((R(d, q, "pomcpow", "host") for d, q in groups), [])
    allr = sum((R(d, q, "exact", "host") for d, q in groups), [])
    pool_p, pool_h = p_greater(allp, allr), p_greater(allh, allr)
    w(f"| all | | {len(allp)} | {med(allp)} | {med(allh)} | {med(allr)} | {fp(pool_p)} | | {fp(pool_h)} | |\n")
    for name, pool, adj in [("paper", pool_p, hp), ("host", pool_h, hh)]:
        ok = pool > 0.05 and all(np.isnan(x) or x > 0.05 for x in adj)
        w(f"- {name}: **{'not significantly worse' if ok else 'significantly worse'}** than the exact reference.")
    w("")

    w("## 2. Paper against host, the same missions\n")
    w("| field | Q | n | identical | median abs diff | max abs diff | median diff (paper - host) | p(paper worse) | p(host worse) |")
    w("|---|---|---|---|---|---|---|---|---|")
    rows = groups + [("all", "")]
    for d, q in rows:
        if d == "all":
            x, y = np.array(allp), np.array(allh)
        else:
            x, y = np.array(R(d, q, "pomcpow", "paper")), np.array(R(d, q, "pomcpow", "host"))
        diff = x - y
        w(f"| {field_file(d) if d != 'all' else 'all'} | {q} | {len(x)} | {int(np.sum(diff == 0))} | "
          f"{np.median(np.abs(diff)):.4f} | {np.max(np.abs(diff)):.4f} | {np.median(diff):+.4f} | "
          f"{fp(p_greater(x, y))} | {fp(p_greater(y, x))} |")
    w("")

    w("## 3. The planner against the baselines, per profile\n")
    w("p tests 'POMCPOW lower': baseline - POMCPOW > 0.\n")
    w("| field | Q | median POMCPOW paper | median POMCPOW host | median random | median lawnmower | p(< random) paper | p(< random) host | p(< lawnmower) paper | p(< lawnmower) host |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    allrand = sum((R(d, q, "random", "host") for d, q in groups), [])
    alllawn = sum((R(d, q, "lawnmower", "host") for d, q in groups), [])
    cells = {"paper": [0, 0], "host": [0, 0]}
    for d, q in groups + [("all", "")]:
        if d == "all":
            P, H, Rn, Lw = allp, allh, allrand, alllawn
        else:
            P, H = R(d, q, "pomcpow", "paper"), R(d, q, "pomcpow", "host")
            Rn, Lw = R(d, q, "random", "host"), R(d, q, "lawnmower", "host")
        ps = [p_greater(Rn, P), p_greater(Rn, H), p_greater(Lw, P), p_greater(Lw, H)]
        if d != "all":
            cells["paper"][0] += ps[0] < 0.05
            cells["host"][0] += ps[1] < 0.05
            cells["paper"][1] += ps[2] < 0.05
            cells["host"][1] += ps[3] < 0.05
        w(f"| {field_file(d) if d != 'all' else 'all'} | {q} | {med(P)} | {med(H)} | {med(Rn)} | {med(Lw)} | "
          + " | ".join(fp(p) for p in ps) + " |")
    w("")
    for prof in ["paper", "host"]:
        w(f"- {prof}: significantly below random in {cells[prof][0]} of 8 cells, below the "
          f"lawnmower in {cells[prof][1]} of 8.")
    w("")

    w("## Wall time\n")
    w("| step | seconds (flown this invocation; 0 when cached) |")
    w("|---|---|")
    for k, v in times.items():
        w(f"| {k} | {v:.1f} |")
    w(f"| total script | {time.monotonic() - t_start:.1f} |\n")
    secs = [float(r["seconds"]) for r in cache.rows.values()]
    w(f"{len(secs)} missions in the runs CSV, {sum(secs):.0f} s of mission time in all, "
      f"{jobs} at once.")
    report.write_text("\n".join(L) + "\n")
    print(f"wrote {report}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
