"""Tests every cell of the team-share study (docs/results/team-share/runs.csv).

One-sided Wilcoxon signed-rank tests (scipy), H1: the planner's RMSE is lower, paired by
dataset, quantile set, team size and seed. Prints, per team size, the median RMSE of each
setting in each dataset x quantile-set cell with the p-values of POMCPOW (with the
paper's planner, share_weight = 1, and with the share, share_weight = 0) against the
random walk, the lawnmower and greedy (the paper's greedy, share_weight = 1), then the
cells won and the pooled p-values.

    python3 docs/results/team-share/summarise.py [runs.csv]
"""

import collections
import csv
import statistics
import sys

from scipy.stats import wilcoxon

path = sys.argv[1] if len(sys.argv) > 1 else "docs/results/team-share/runs.csv"
runs = collections.defaultdict(dict)
for r in csv.DictReader(open(path)):
    setting = r["planner"] if r["planner"] in ("random", "lawnmower") else f"{r['planner']}-w{r['share_weight']}"
    cell = (r["robots"], r["dataset"].split("/")[-1].removesuffix(".npy"), r["quantiles"])
    runs[(cell, setting)][r["seed"]] = float(r["rmse"])


def p_lower(a, b):
    seeds = sorted(a)
    x, y = [a[s] for s in seeds], [b[s] for s in seeds]
    if x == y:
        return 1.0
    return wilcoxon(x, y, alternative="less").pvalue


cells = sorted({c for c, _ in runs})
planners = ["pomcpow-w1", "pomcpow-w0"]
baselines = ["random", "lawnmower", "greedy-w1", "greedy-w0"]
for team in sorted({c[0] for c in cells}, key=int):
    print(f"\n## {team} drones\n")
    print("| field | set | " + " | ".join(planners + baselines) + " | w1 p (random, lawnmower, greedy) | w0 p (random, lawnmower, greedy, greedy-w0) |")
    print("|" + " --- |" * (2 + len(planners) + len(baselines) + 2))
    won = collections.Counter()
    pooled = collections.defaultdict(lambda: ([], []))
    for cell in [c for c in cells if c[0] == team]:
        med = [f"{statistics.median(runs[(cell, s)].values()):.3f}" for s in planners + baselines]
        ps = {}
        for p in planners:
            for b in baselines:
                if p == "pomcpow-w1" and b == "greedy-w0":
                    continue
                ps[(p, b)] = p_lower(runs[(cell, p)], runs[(cell, b)])
                won[(p, b)] += ps[(p, b)] < 0.05
                for s in runs[(cell, p)]:
                    pooled[(p, b)][0].append(runs[(cell, p)][s])
                    pooled[(p, b)][1].append(runs[(cell, b)][s])
        w1 = ", ".join(f"{ps[('pomcpow-w1', b)]:.2g}" for b in baselines[:3])
        w0 = ", ".join(f"{ps[('pomcpow-w0', b)]:.2g}" for b in baselines)
        print(f"| {cell[1]} | {cell[2]} | " + " | ".join(med) + f" | {w1} | {w0} |")
    n = len([c for c in cells if c[0] == team])
    print()
    for (p, b), (x, y) in sorted(pooled.items()):
        print(f"- {p} below {b}: {won[(p, b)]} of {n} cells (p < 0.05), pooled p = {wilcoxon(x, y, alternative='less').pvalue:.1e}")
