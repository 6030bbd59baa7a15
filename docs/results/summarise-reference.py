"""The bounded core against the exact reference, recomputed with scipy and statsmodels
from the JSON that `qipp compare-reference --out FILE` writes (independent of the Rust
statistics): per field and quantile set the median RMSEs and the one-sided Wilcoxon p
for "bounded is worse", Holm-adjusted over the groups; and the test over all pairs.

    python3 docs/results/summarise-reference.py docs/results/reference-compare-80.json.gz [SEEDS]

SEEDS (optional) keeps only the first SEEDS seeds of each group.
"""
import gzip
import json
import sys

import numpy as np
from scipy.stats import wilcoxon
from statsmodels.stats.multitest import multipletests

path = sys.argv[1]
data = json.load(gzip.open(path) if path.endswith(".gz") else open(path))
keep = int(sys.argv[2]) if len(sys.argv) > 2 else None
groups = {}
for r in data["runs"]:
    groups.setdefault((r["field"], r["quantiles"]), []).append(r)
rows, pooled_b, pooled_r = [], [], []
for (field, q), runs in groups.items():
    runs = sorted(runs, key=lambda r: r["seed"])[:keep]
    b = np.array([r["bounded"]["rmse"] for r in runs])
    x = np.array([r["reference"]["rmse"] for r in runs])
    pooled_b += list(b)
    pooled_r += list(x)
    p = wilcoxon(b, x, alternative="greater").pvalue
    rows.append((field, q, len(runs), np.median(b), np.median(x), p))
adj = multipletests([r[5] for r in rows], method="holm")[1]
print("| field | Q | seeds | median RMSE bounded | median RMSE reference | p(bounded worse) | Holm |")
print("|---|---|---|---|---|---|---|")
for r, a in zip(rows, adj):
    print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.4f} | {r[4]:.4f} | {r[5]:.3f} | {a:.3f} |")
p_all = wilcoxon(pooled_b, pooled_r, alternative="greater").pvalue
print(f"\nall {len(pooled_b)} pairs: p(bounded worse) = {p_all:.3f}; "
      f"median RMSE bounded {np.median(pooled_b):.4f}, reference {np.median(pooled_r):.4f}")
ok = p_all > 0.05 and all(a > 0.05 for a in adj)
print("bounded not significantly worse" if ok else "bounded SIGNIFICANTLY WORSE")
