#!/usr/bin/env python3
"""Tables of the estimators study from its runs.csv (one row per mission, every estimator
scored on the same flight): RMSE by estimator x planner x cell, the default-estimator
rule, interval coverage and width by estimator x dataset x quantile set x team size.

Usage: python3 docs/results/estimators/summarise.py RUNS.csv > docs/results/estimators/tables.md
Needs numpy and scipy.
"""
import csv
import sys
from collections import defaultdict

import numpy as np
from scipy.stats import wilcoxon

EST = ["pooled", "declustered"]


def short(dataset):
    return dataset.rsplit("/", 1)[-1].replace(".npy", "").replace("chl-2021-04-", "baltic-")


def load(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def f(x, d=4):
    return f"{x:.{d}f}"


def main():
    rows = load(sys.argv[1])
    planners = sorted({r["planner"] for r in rows}, key=["pomcpow", "greedy", "random", "lawnmower"].index)
    cells = sorted({(short(r["dataset"]), r["quantiles"]) for r in rows})
    teams = sorted({int(r["robots"]) for r in rows})
    val = lambda r, c: float(r[c])
    print(f"{len(rows)} missions: {len(cells)} dataset x quantile-set cells, planners "
          f"{', '.join(planners)}, teams {', '.join(map(str, teams))}.\n")

    print("## Mean RMSE by estimator, pooled over every mission\n")
    allp = {e: np.mean([val(r, f"rmse_{e}") for r in rows]) for e in EST}
    orc = np.mean([val(r, "oracle_rmse") for r in rows])
    print(table(["estimator", "mean RMSE", "ratio to pooled"],
                [[e, f(allp[e]), f(allp[e] / allp["pooled"], 3)] for e in EST]
                + [["oracle (pooled, noise-free values)", f(orc), f(orc / allp["pooled"], 3)]]))

    print("\n## The rule: lowest RMSE pooled, never worse than pooled for any planner\n")
    out, ok = [], {e: True for e in EST}
    for p in planners:
        sub = [r for r in rows if r["planner"] == p]
        a = np.array([val(r, "rmse_pooled") for r in sub])
        b = np.array([val(r, "rmse_declustered") for r in sub])
        d = b - a
        p_less = wilcoxon(b, a, alternative="less").pvalue if np.any(d != 0) else 1.0
        p_greater = wilcoxon(b, a, alternative="greater").pvalue if np.any(d != 0) else 1.0
        if b.mean() > a.mean():
            ok["declustered"] = False
        out.append([p, len(sub), f(a.mean()), f(b.mean()), f(b.mean() / a.mean(), 3),
                    f(np.mean(d < 0), 2), f"{p_less:.2g}", f"{p_greater:.2g}"])
    print(table(["planner", "missions", "pooled", "declustered", "ratio", "share declustered lower",
                 "Wilcoxon p (declustered lower)", "p (declustered higher)"], out))
    qualify = [e for e in EST if ok[e]]
    best = min(qualify, key=lambda e: allp[e])
    print(f"\nQualifying (mean RMSE never above pooled's for a planner): {', '.join(qualify)}; "
          f"lowest pooled RMSE among them: **{best}**.\n")

    print("## Mean RMSE by estimator x planner x cell (teams pooled)\n")
    out = []
    for c in cells:
        for p in planners:
            sub = [r for r in rows if (short(r["dataset"]), r["quantiles"]) == c and r["planner"] == p]
            m = {e: np.mean([val(r, f"rmse_{e}") for r in sub]) for e in EST}
            o = np.mean([val(r, "oracle_rmse") for r in sub])
            out.append([c[0], c[1], p, f(m["pooled"]), f(m["declustered"]),
                        f(m["declustered"] / m["pooled"], 3), f(o)])
    print(table(["dataset", "quantiles", "planner", "pooled", "declustered", "ratio", "oracle"], out))

    for rule, col in [("calibrated block bootstrap (the default interval)", "cover"), ("Student-t over images, not calibrated", "cover_t")]:
        print(f"\n## 90 % interval coverage, {rule}: share of (mission, quantile) pairs held\n")
        out = []
        worst = {e: 1.0 for e in EST}
        for c in cells:
            for t in teams:
                sub = [r for r in rows if (short(r["dataset"]), r["quantiles"]) == c and int(r["robots"]) == t]
                cov = {e: np.mean([val(r, f"{col}_{e}") for r in sub]) for e in EST}
                for e in EST:
                    worst[e] = min(worst[e], cov[e])
                line = [c[0], c[1], t] + [f(cov[e], 3) for e in EST]
                if col == "cover":
                    line += [f(np.median([val(r, f"width_{e}") for r in sub])) for e in EST]
                out.append(line)
        head = ["dataset", "quantiles", "team"] + [f"{e}" for e in EST]
        if col == "cover":
            head += [f"median width {e}" for e in EST]
        print(table(head, out))
        total = {e: np.mean([val(r, f"{col}_{e}") for r in rows]) for e in EST}
        print("\nPooled over cells: " + ", ".join(f"{e} {f(total[e], 3)}" for e in EST)
              + "; lowest cell: " + ", ".join(f"{e} {f(worst[e], 3)}" for e in EST) + ".")
        by_planner = [[p] + [f(np.mean([val(r, f"{col}_{e}") for r in rows if r["planner"] == p]), 3) for e in EST]
                      for p in planners]
        print("\nBy planner:\n")
        print(table(["planner"] + EST, by_planner))
    print("\nWidths are the median over missions of the mean width over the mission's quantiles "
          "(field units: values normalised to [0, 1]).")


main()
