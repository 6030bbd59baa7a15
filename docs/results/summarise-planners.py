"""Summarise planners-baltic.csv: median RMSE per field, quantile set and planner, and a
one-sided Wilcoxon test (scipy) of 'POMCPOW lower than random' on the paired seeds."""
import csv, sys, statistics
from collections import defaultdict
from scipy.stats import wilcoxon
rows = list(csv.DictReader(open(sys.argv[1] if len(sys.argv) > 1 else "docs/results/planners-baltic.csv")))
by = defaultdict(dict)
for r in rows:
    by[(r["field"], r["quantiles"], r["planner"])][int(r["seed"])] = float(r["rmse"])
print("| field | quantiles | POMCPOW median | random median | lawnmower median | POMCPOW < random (p) | POMCPOW < lawnmower (p) |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for field in sorted({k[0] for k in by}):
    for q in ["quartiles", "extrema"]:
        p, r, l = (by[(field, q, x)] for x in ["pomcpow", "random", "lawnmower"])
        seeds = sorted(p)
        pr = wilcoxon([r[s] for s in seeds], [p[s] for s in seeds], alternative="greater").pvalue
        pl = wilcoxon([l[s] for s in seeds], [p[s] for s in seeds], alternative="greater").pvalue
        print(f"| 2021-04-{field} | {q} | {statistics.median(p.values()):.4f} | {statistics.median(r.values()):.4f} | {statistics.median(l.values()):.4f} | {pr:.3g} | {pl:.3g} |")
