#!/usr/bin/env python3
"""Reference vectors for qipp's quantiles (qipp-core) and exact GP (qipp-sim).

Rerun from the workspace root:  python3 tests/vectors/make_vectors.py
Deterministic (fixed seeds, no timestamps); writes next to this file:

- quantiles.json
  "cases": data (raw order, NaN stored as null = no-data, dropped before sorting), the
  probabilities p, numpy.quantile(data, p) (default 'linear', Hyndman-Fan 7) and
  scipy.stats.mstats.mjci(data, prob=p) (Maritz-Jarrett se; null where scipy gives nan),
  with m = int(p n + 0.5) per p. scipy is nan when m <= 1 or m >= n (its beta.cdf
  rejects the shape 0 / negative) and, for heavily tied data, when C2 - C1^2 rounds
  below 0. Data are rounded to 6 significant digits so the files stay small (and parse
  exactly); the references are computed on the rounded values. "quantile_bits" holds
  numpy's values as IEEE-754 hex so the Rust test can demand bit equality.
  "mj_careful": the same Maritz-Jarrett se computed without scipy's rounding (exact
  k/n boundaries, accurate-side weight differences, sums about x(m)); scipy's weights
  sum to 1 only within ~1e-12 at n = 15625 ("mjci_wsum_err"), which its unshifted
  C2 - C1^2 turns into up to ~4e-9 relative error in the se.
  "betainc": I_x(a, b) by mpmath (40 digits) on a grid, with scipy.special.betainc
  beside it ("scipy"); a, b, x also as IEEE-754 hex bits ("*_bits") so the Rust test
  reads the exact inputs.
- gp_sklearn.json
  "cases": exact GP posterior from sklearn GaussianProcessRegressor with
  kernel = ConstantKernel(signal_var, 'fixed') * RBF(lengthscale_m, 'fixed'),
  alpha = noise_sd^2, optimizer=None, normalize_y=False, fitted on y - prior_mean
  (prior_mean added back). train_y may hold null (no-data, skipped for the fit).
  "var" is the latent variance std^2 (alpha is not part of the kernel, so sklearn's
  std excludes the noise).
"""
import json
import math
import struct
import warnings
from pathlib import Path

import mpmath
import numpy as np
import scipy
import sklearn
from scipy import special
from scipy.stats import mstats
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

OUT = Path(__file__).resolve().parent
P_ALL = [0.0, 0.001, 0.01, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.999, 1.0]
P_STD = [0.001, 0.01, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.999]


def bits(v):
    return struct.pack(">d", float(v)).hex()


def r6(a):
    """Round to 6 significant digits (short JSON, exact after parsing)."""
    return np.array([float(f"{v:.6g}") for v in np.asarray(a, dtype=float)])


def jnum(v):
    v = float(v)
    return None if np.isnan(v) else v


def mj_careful(sorted_x, p):
    """Maritz-Jarrett se without scipy's rounding: exact boundaries k/n (scipy uses
    i/n - 1/n, so its weights do not telescope), each weight differenced on the accurate
    side (betainc or betaincc), sums taken about x(m) with math.fsum, all n ranks. 0 where
    m <= 1 or m >= n (point mass; scipy gives nan). Also returns scipy's sum(W) - 1."""
    n = sorted_x.size
    m = int(p * n + 0.5)
    if m <= 1 or m >= n:
        return 0.0, 0.0
    a, b = m - 1, n - m
    k = np.arange(n + 1) / n
    F, S = special.betainc(a, b, k), special.betaincc(a, b, k)
    w = np.maximum(np.where(F[1:] <= 0.5, F[1:] - F[:-1], S[:-1] - S[1:]), 0.0)
    d = sorted_x - sorted_x[m - 1]
    s1, s2 = math.fsum(w * d), math.fsum(w * d * d)
    xs = np.arange(1, n + 1, dtype=np.float64) / n
    w_scipy = special.betainc(a, b, xs) - special.betainc(a, b, xs - 1.0 / n)
    return math.sqrt(max(s2 - s1 * s1, 0.0)), float(w_scipy.sum() - 1.0)


def quantile_case(name, data, ps):
    data = np.asarray(data, dtype=float)
    clean = data[~np.isnan(data)]
    n = clean.size
    q = np.quantile(clean, ps)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mj = mstats.mjci(clean, prob=ps)
    ms = [int(p * n + 0.5) for p in ps]
    for m, v in zip(ms, mj):
        if m <= 1 or m >= n:
            assert np.isnan(v), (name, m, n, v)
    careful = [mj_careful(np.sort(clean), p) for p in ps]
    return {
        "name": name,
        "n": int(n),
        "data": [jnum(v) for v in data],
        "p": list(ps),
        "quantile": [float(v) for v in q],
        "quantile_bits": [bits(v) for v in q],
        "mjci": [jnum(v) for v in mj],
        "m": ms,
        "mj_careful": [v for v, _ in careful],
        "mjci_wsum_err": [e for _, e in careful],
    }


def betainc_mp(a, b, x):
    """I_x(a, b) by mpmath at 40 digits (None if its series does not converge); the
    smaller of I and 1 - I is computed directly."""
    with mpmath.workdps(40):
        try:
            xm = mpmath.mpf(x)
            if x <= a / (a + b):
                return float(mpmath.betainc(a, b, 0, xm, regularized=True))
            return float(1 - mpmath.betainc(b, a, 0, 1 - xm, regularized=True))
        except (ValueError, mpmath.libmp.NoConvergence):
            return None


def quantile_vectors():
    rng = np.random.default_rng(20240611)
    cases = [
        quantile_case("n1", [3.5], P_ALL),
        quantile_case("n2", [2.0, -1.0], P_ALL),
        quantile_case("n3", [1.0, 4.0, 2.0], P_ALL),
        quantile_case("n4", [0.3, -0.2, 0.9, 0.1], P_ALL),
        quantile_case("n5", [5.0, 1.0, 4.0, 2.0, 3.0], P_ALL),
        quantile_case(
            "ties20",
            [1, 1, 1, 2, 2, 3, 3, 3, 3, 5, 5, 5, 5, 5, 8, 8, 9, 9, 9, 9],
            P_ALL,
        ),
        quantile_case("all_equal10", [0.7] * 10, P_ALL),
    ]
    heavy = np.full(625, 5.0)
    heavy[::7] = 6.0
    cases.append(quantile_case("ties_heavy625", heavy, P_STD))
    with_nan = r6(rng.normal(0.4, 0.1, size=40))
    with_nan[[0, 7, 8, 21, 39]] = np.nan
    cases.append(quantile_case("nan40", with_nan, P_ALL))
    cases.append(quantile_case("uniform_int30", rng.integers(0, 6, size=30).astype(float), P_ALL))
    for n in (625, 15625):
        cases.append(quantile_case(f"normal{n}", r6(rng.normal(0.0, 1.0, size=n)), P_STD))
        cases.append(quantile_case(f"lognormal{n}", r6(rng.lognormal(0.0, 1.0, size=n)), P_STD))
    # Field-like values in [0, 1] with an offset mean (the lake's normalised intensity).
    cases.append(quantile_case("beta625", r6(rng.beta(2.0, 5.0, size=625)), P_STD))
    cases.append(quantile_case("beta1024", r6(rng.beta(5.0, 2.0, size=1024)), P_STD))

    grid = []
    shapes = [0.5, 1.0, 2.0, 3.7, 10.0, 37.5, 100.0, 624.0, 1000.0, 7812.0, 15624.0]
    for a in shapes:
        for b in shapes:
            mean = a / (a + b)
            sd = np.sqrt(a * b / ((a + b) ** 2 * (a + b + 1)))
            xs = {1e-6, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1 - 1e-6}
            xs |= {mean + k * sd for k in (-8, -4, -1, -0.1, 0, 0.1, 1, 4, 8)}
            for x in sorted(xs):
                if not 0.0 < x < 1.0:
                    continue
                v = betainc_mp(a, b, x)
                if v is None or v < 1e-280 or v > 1.0 - 1e-16:
                    continue
                grid.append(
                    {"a": a, "b": b, "x": x, "value": v, "scipy": float(special.betainc(a, b, x)),
                     "a_bits": bits(a), "b_bits": bits(b), "x_bits": bits(x)}
                )
    return {
        "generator": "tests/vectors/make_vectors.py",
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "mpmath": mpmath.__version__,
        "cases": cases,
        "betainc": grid,
    }


def field(x, y):
    return 0.5 + 0.3 * np.sin(x / 10.0) * np.cos(y / 8.0) + 0.1 * np.tanh((x - 40.0) / 15.0)


def gp_case(rng, name, n, s2, ell, noise, m0, clustered=False, n_nan=0):
    if clustered:
        # Images: 5 x 5 pixel footprints around a few drone stops (duplicates nearby).
        centres = rng.uniform([5.0, 5.0], [75.0, 55.0], size=(n // 25, 2))
        off = (np.arange(5) - 2) * 0.64
        px = np.array([[dx, dy] for dx in off for dy in off])
        X = (centres[:, None, :] + px[None, :, :]).reshape(-1, 2)
    else:
        X = rng.uniform([0.0, 0.0], [80.0, 60.0], size=(n, 2))
    X = np.round(X, 4)
    y = field(X[:, 0], X[:, 1]) + rng.normal(0.0, noise, size=X.shape[0])
    y = r6(y)
    if n_nan:
        y[rng.choice(X.shape[0], size=n_nan, replace=False)] = np.nan
    keep = ~np.isnan(y)
    Xt = np.round(rng.uniform([0.0, 0.0], [80.0, 60.0], size=(50, 2)), 4)
    Xt = np.vstack([Xt, [[-40.0, -40.0], [200.0, 30.0]], X[:2]])  # far away and on data
    kernel = ConstantKernel(s2, "fixed") * RBF(length_scale=ell, length_scale_bounds="fixed")
    gpr = GaussianProcessRegressor(kernel=kernel, alpha=noise**2, optimizer=None, normalize_y=False)
    gpr.fit(X[keep], y[keep] - m0)
    mean, std = gpr.predict(Xt, return_std=True)
    return {
        "name": name,
        "settings": {"lengthscale_m": ell, "signal_var": s2, "noise_sd": noise, "prior_mean": m0},
        "train_x": X.tolist(),
        "train_y": [jnum(v) for v in y],
        "test_x": Xt.tolist(),
        "mean": (mean + m0).tolist(),
        "var": (std**2).tolist(),
    }


def gp_vectors():
    rng = np.random.default_rng(7)
    cases = [
        gp_case(rng, "n1", 1, 1.0, 12.0, 0.05, 0.0),
        gp_case(rng, "n10_l5", 10, 0.3, 5.0, 0.05, 0.5),
        gp_case(rng, "n50", 50, 1.0, 12.0, 0.05, 0.5),
        gp_case(rng, "n120_images_nan", 125, 1.0, 12.0, 0.05, 0.5, clustered=True, n_nan=7),
        gp_case(rng, "n300", 300, 1.0, 12.0, 0.05, 0.0),
        gp_case(rng, "n300_l5_s03", 300, 0.3, 5.0, 0.05, 0.5),
        gp_case(rng, "n300_images", 300, 0.3, 12.0, 0.05, 0.5, clustered=True),
    ]
    return {
        "generator": "tests/vectors/make_vectors.py",
        "sklearn": sklearn.__version__,
        "cases": cases,
    }


def main():
    for fname, obj in (("quantiles.json", quantile_vectors()), ("gp_sklearn.json", gp_vectors())):
        path = OUT / fname
        path.write_text(json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")
        print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
