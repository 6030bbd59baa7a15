#!/usr/bin/env python3
"""Reference vectors for qipp-sim's `stats` module, computed with scipy and numpy.

Writes `wilcoxon.json` next to this file:
- "wilcoxon": cases for `scipy.stats.wilcoxon(x, y, alternative=alt)` with scipy's
  defaults (zero_method="wilcox", correction=False, method="auto");
- "box": `numpy.percentile(x, [25, 50, 75])` and matplotlib's 1.5 IQR whisker rule
  (cbook.boxplot_stats, re-implemented here because matplotlib is not a dependency).

Every float is also stored as the hex of its IEEE-754 bits ("*_bits") so the Rust test
reads the exact inputs and expected values (JSON decimal parsing may be off by an ulp).
Deterministic: fixed seeds, no timestamps. Run: python3 tests/vectors/make_wilcoxon.py
"""
import json
import struct
import warnings
from pathlib import Path

import numpy as np
import scipy
from scipy import stats

ALTS = ["greater", "less", "two-sided"]


def bits(v):
    return struct.pack(">d", float(v)).hex()


def auto_method(x, y):
    """scipy 1.17's method="auto" rule (used only to label the cases)."""
    d = np.asarray(x, float) - np.asarray(y, float)
    nz = np.abs(d[d != 0])
    ties = len(np.unique(nz)) < len(nz)
    if len(d) > 50:
        return "asymptotic"
    if not ties and np.count_nonzero(d == 0) == 0:
        return "exact"
    if len(d) <= 13:
        return "permutation"
    return "asymptotic"


cases = []


def add(name, x, y):
    """One input pair with scipy's result for each alternative."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    d = x - y
    case = {
        "name": name,
        "x_bits": [bits(t) for t in x],
        "y_bits": [bits(t) for t in y],
        "n_nonzero": int(np.count_nonzero(d != 0)),
    }
    if np.count_nonzero(d) == 0:
        # scipy: p = 1 (<= 13 pairs), NaN (more), ValueError (1 pair); we return an error.
        case["expect_error"] = "all_zero"
    else:
        case["method"] = auto_method(x, y)
        results = {}
        for alt in ALTS:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = stats.wilcoxon(x, y, alternative=alt)
            results[alt] = {
                "statistic": float(r.statistic),
                "pvalue": float(r.pvalue),
                "statistic_bits": bits(r.statistic),
                "pvalue_bits": bits(r.pvalue),
            }
        case["results"] = results
    cases.append(case)


rng = np.random.default_rng(20240611)

# Continuous data (no ties, no zeros) for every n in 1..=60 and some larger ones:
# exact up to 50, normal approximation above. Shifts vary so p spans 1e-15 .. 1.
for n in list(range(1, 61)) + [64, 75, 100, 150, 200]:
    shift = [0.0, 0.3, -0.4, 1.0][n % 4]
    x = rng.normal(1.0, 1.0, n)
    y = x - shift - rng.normal(0.0, 1.0, n)
    add(f"continuous/n{n}", x, y)

# All differences positive: the smallest possible p-values.
for n in [1, 2, 10, 20, 30, 49, 50, 51, 60, 200]:
    y = rng.uniform(0.0, 1.0, n)
    add(f"all_positive/n{n}", y + rng.uniform(0.1, 1.0, n), y)

# Ties (differences rounded to a coarse grid), around the 13/14 and 50/51 switches.
for n in [2, 4, 5, 8, 10, 12, 13, 14, 15, 20, 30, 49, 50, 51, 52, 60, 100, 200]:
    d = np.round(rng.normal(0.2, 0.5, n), 1)
    d[d == 0] = 0.1
    add(f"ties/n{n}", d, np.zeros(n))

# Zeros (identical pairs) with otherwise continuous data.
for n, z in [(2, 1), (3, 1), (5, 2), (10, 1), (13, 1), (13, 5), (14, 1), (20, 3),
             (25, 10), (49, 1), (50, 1), (51, 1), (51, 2), (52, 3), (80, 7), (200, 20)]:
    x = rng.normal(0.5, 0.3, n)
    y = x - rng.normal(0.1, 0.2, n)
    idx = rng.choice(n, size=z, replace=False)
    y[idx] = x[idx]
    add(f"zeros/n{n}_z{z}", x, y)

# Ties and zeros together.
for n in [6, 13, 14, 40, 50, 51, 120]:
    d = np.round(rng.normal(0.1, 0.4, n), 1)
    add(f"ties_zeros/n{n}", d, np.zeros(n))

# Symmetric ties of opposite sign; a single non-zero among zeros.
add("symmetric/n8", [1, -1, 2, -2, 3, -3, 4, -4], np.zeros(8))
add("symmetric/n20", np.tile([1.0, -1.0, 2.0, -2.0], 5), np.zeros(20))
add("one_nonzero/n5", [0, 0, 0, 0, 1.5], np.zeros(5))
add("one_nonzero/n30", np.r_[np.zeros(29), -2.0], np.zeros(30))
add("all_tied/n10", np.full(10, 0.25), np.zeros(10))
add("all_tied/n60", np.full(60, -0.25), np.zeros(60))

# Infinite differences rank highest.
add("infinite/n6", [np.inf, 1.0, -2.0, 3.0, 0.5, 4.0], np.zeros(6))
add("infinite/n7_tied", [np.inf, np.inf, -2.0, 3.0, 0.5, 4.0, -np.inf], np.zeros(7))

# Study-like: RMSE of two settings paired by seed (B slightly better than A).
for n in [24, 50, 96, 192]:
    base = rng.gamma(2.0, 0.05, n)
    a = base + rng.normal(0.0, 0.02, n)
    b = base * 0.9 + rng.normal(0.0, 0.02, n)
    add(f"study/n{n}", a, b)

# All zero differences: errors.
add("all_zero/n1", [1.0], [1.0])
add("all_zero/n5", np.arange(5.0), np.arange(5.0))
add("all_zero/n60", np.arange(60.0), np.arange(60.0))


def boxplot_stats(x):
    """matplotlib.cbook.boxplot_stats(x, whis=1.5) for one 1-D sample."""
    x = np.asarray(x, float)
    x = x[~np.isnan(x)]
    q1, med, q3 = np.percentile(x, [25, 50, 75])
    iqr = q3 - q1
    loval = q1 - 1.5 * iqr
    hival = q3 + 1.5 * iqr
    wiskhi = x[x <= hival]
    whishi = q3 if len(wiskhi) == 0 or np.max(wiskhi) < q3 else np.max(wiskhi)
    wisklo = x[x >= loval]
    whislo = q1 if len(wisklo) == 0 or np.min(wisklo) > q1 else np.min(wisklo)
    fliers = np.sort(x[(x < whislo) | (x > whishi)])
    return {
        "q1_bits": bits(q1), "median_bits": bits(med), "q3_bits": bits(q3),
        "whisker_lo_bits": bits(whislo), "whisker_hi_bits": bits(whishi),
        "min_bits": bits(np.min(x)), "max_bits": bits(np.max(x)),
        "outliers_bits": [bits(t) for t in fliers],
        "q1": float(q1), "median": float(med), "q3": float(q3),
    }


box = []
for n in [1, 2, 3, 4, 5, 7, 10, 11, 33, 100, 101]:
    x = rng.lognormal(-2.0, 0.6, n)
    if n >= 10:
        x[0] = 2.0  # an outlier
    box.append({"name": f"lognormal/n{n}", "x_bits": [bits(t) for t in x], **boxplot_stats(x)})
box.append({"name": "ties", "x_bits": [bits(t) for t in [1, 1, 1, 2, 2, 9]],
            **boxplot_stats([1, 1, 1, 2, 2, 9])})

out = {
    "generator": "tests/vectors/make_wilcoxon.py",
    "scipy": scipy.__version__,
    "numpy": np.__version__,
    "wilcoxon": cases,
    "box": box,
}
path = Path(__file__).with_name("wilcoxon.json")
# One case per line: compact but still diffable.
lines = ["{"]
for key in ["generator", "scipy", "numpy"]:
    lines.append(f" {json.dumps(key)}: {json.dumps(out[key])},")
for key in ["wilcoxon", "box"]:
    lines.append(f" {json.dumps(key)}: [")
    rows = [" " + json.dumps(c, separators=(",", ":")) for c in out[key]]
    lines.append(",\n".join(rows))
    lines.append(" ]," if key == "wilcoxon" else " ]")
lines.append("}")
path.write_text("\n".join(lines) + "\n")
print(f"wrote {len(cases)} wilcoxon cases and {len(box)} box cases to {path}")
