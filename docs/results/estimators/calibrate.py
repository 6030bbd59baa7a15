#!/usr/bin/env python3
"""Calibration of the interval's inflation from RUN.json files (calibrate.sh): per
estimator and for missions whose images lie in fewer than / at least 10 blocks of 4 x 4
cells, the 90 % quantile of |estimate - truth| / half-width over (mission, quantile)
pairs, and the share of pairs the recorded interval holds."""
import glob
import json
import sys

import numpy as np

FEW_UNITS = 10
z, held = {}, {}
for fn in sorted(glob.glob(sys.argv[1] + "/*.json")):
    d = json.load(open(fn))
    t = np.array(d["true_values"])
    blocks = {(c[0] // 4, c[1] // 4) for r in d["robots"] for c in r["path"][1:]}
    group = "few" if len(blocks) < FEW_UNITS else "many"
    for e in ["pooled", "declustered"]:
        x = d["estimates"][e]
        v, lo, hi = (np.array(x[k]) for k in ["values", "lower", "upper"])
        h = np.maximum((hi - lo) / 2, 1e-300)
        z.setdefault((e, group), []).extend(np.abs(v - t) / h)
        held.setdefault((e, group), []).extend((lo <= t) & (t <= hi))
for k in sorted(z):
    a = np.array(z[k])
    print(f"{k[0]:12s} {k[1]:5s} pairs {len(a):4d}  90% quantile of |err|/half-width "
          f"{np.quantile(a, 0.9):.3f}  share held {np.mean(held[k]):.3f}")
