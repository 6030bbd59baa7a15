#!/usr/bin/env python3
"""Reference values for core's estimators (core/src/estimate), computed with numpy only,
without qipp.

Run: python3 core/tests/vectors/make_estimate_vectors.py > core/tests/vectors/estimate.json
core/tests/estimate_vectors.rs compares the Rust estimators with that file.

Every float is stored as its IEEE-754 bits (an unsigned integer) so that it round-trips
exactly. Each case is a set of samples (value, cell col, cell row, image id) and a count
for every distinct image (ascending id), as a bootstrap resample would give:
- pooled: numpy.quantile (linear) of the values with each image's pixels repeated
  `count` times (numpy.repeat), the paper's estimate of that resample;
- weights: the cell-declustering weight of each sample, samples ordered by
  (value, image, row, col): count(image) / (sum of count over the samples in its block of
  4 x 4 cells);
- declustered: the weighted linear quantile of the values under those weights: centres
  c_k = cumsum(w)_k - w_k / 2 of the positive weights, rescaled to [0, 1], numpy.interp;
- weighted: the same weighted quantile on arbitrary weights (some zero).
"""
import json
import struct

import numpy as np

BLOCK = 4


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def weighted_quantile(x, w, p):
    keep = w > 0
    x, w = x[keep], w[keep]
    c = np.cumsum(w) - w / 2
    if len(x) == 1 or c[-1] == c[0]:
        return x[-1] if len(x) else float("nan")
    pos = (c - c[0]) / (c[-1] - c[0])
    return np.interp(p, pos, x)


def case(rng, n_images, px_per_image, grid, q, tie_values=False):
    ids = np.sort(rng.choice(10_000, size=n_images, replace=False))
    samples = []
    for im in ids:
        col, row = rng.integers(0, grid, size=2)
        k = rng.integers(1, px_per_image + 1)
        vals = rng.normal(0.5, 0.2, size=k)
        if tie_values:
            vals = np.round(vals, 1)
        for v in vals:
            samples.append((float(v), int(col), int(row), int(im)))
    counts = rng.integers(0, 3, size=n_images)
    counts[rng.integers(0, n_images)] += 1  # at least one image counted
    count_of = dict(zip(ids.tolist(), counts.tolist()))
    order = sorted(samples, key=lambda s: (s[0], s[3], s[2], s[1]))
    x = np.array([s[0] for s in order])
    m = np.array([count_of[s[3]] for s in order], dtype=float)
    block = [(s[2] // BLOCK, s[1] // BLOCK) for s in order]
    total = {}
    for b, mm in zip(block, m):
        total[b] = total.get(b, 0.0) + mm
    w = np.array([mm / total[b] if mm > 0 and total[b] > 0 else 0.0 for b, mm in zip(block, m)])
    expanded = np.repeat(x, m.astype(int))
    pooled = [np.quantile(expanded, p) for p in q]
    declustered = [weighted_quantile(x, w, p) for p in q]
    # shuffle the input order: the estimators must not depend on it
    perm = rng.permutation(len(samples))
    return {
        "samples": [[bits(samples[i][0]), *samples[i][1:]] for i in perm],
        "counts": counts.tolist(),
        "q": [bits(p) for p in q],
        "pooled": [bits(v) for v in pooled],
        "weights": [bits(v) for v in w],
        "declustered": [bits(v) for v in declustered],
    }


def weighted_case(rng, n, q):
    x = np.sort(rng.normal(size=n))
    w = rng.exponential(size=n)
    w[rng.random(n) < 0.2] = 0.0
    if not (w > 0).any():
        w[0] = 1.0
    return {
        "values": [bits(v) for v in x],
        "weights": [bits(v) for v in w],
        "q": [bits(p) for p in q],
        "expected": [bits(weighted_quantile(x, w, p)) for p in q],
    }


def main():
    rng = np.random.default_rng(20261224)
    sets = [[0.1, 0.5, 0.9], [0.0, 0.25, 0.5, 0.75, 1.0], [0.5, 0.9, 0.95, 0.99]]
    cases = []
    for k in range(40):
        q = sets[k % len(sets)]
        cases.append(case(rng, int(rng.integers(1, 30)), 25, 20, q, tie_values=k % 5 == 4))
    weighted = [weighted_case(rng, int(rng.integers(1, 60)), sets[k % 3]) for k in range(40)]
    json.dump({"block_cells": BLOCK, "cases": cases, "weighted": weighted}, __import__("sys").stdout)


main()
