#!/usr/bin/env python3
"""Reference for qipp-core's posterior draws (core/src/estimate/posterior.rs).

Rerun from the workspace root:  python3 tests/vectors/make_posterior.py
Deterministic (fixed seed); writes posterior.json next to this file.

The sparse GP written densely in numpy, independently of the Rust code: whitened
separable Nystrom features phi(x, y) = sqrt(s2) kron(Lx^-1 kx(ux, x), Ly^-1 ky(uy, y))
on 14 x 11 inducing coordinates spread evenly over 80 m x 60 m (Lx = chol(Kx + 1e-10 I)),
A = I + Phi^T Phi / sigma^2 formed and solved densely. For each prior:

- "as_built": mean m0 = 0, the belief's covariance;
- "gls": the constant mean by generalised least squares, 1^T S^-1 y / 1^T S^-1 1 with
  S = Phi Phi^T + sigma^2 I solved as an n x n system (not by Woodbury, as Rust does);
- "bounded": that mean, and the covariance times lambda^2 = min(1, r / s2),
  r = max(mean((y - m)^2) - sigma^2, sigma^2).
For "gls" and "bounded" the mean is unknown (flat prior): the covariance gains the
universal-kriging term lambda^2 h h^T / (1^T S^-1 1), h = 1 - Phi_T A^-1 Phi^T 1 / sigma^2.

It gives the posterior mean and covariance of the latent field at the test points:
mean = m + Phi_T A^-1 Phi^T (y - m) / sigma^2, cov = lambda^2 Phi_T A^-1 Phi_T^T.
"""
import json
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent
L, S2, SIGMA, M0 = 12.0, 1.0, 0.05, 0.0
W, H, DX, DY = 80.0, 60.0, 14, 11
PIXEL = 0.64


def axis(d, extent):
    u = np.linspace(0.0, extent, d)
    k = np.exp(-((u[:, None] - u[None, :]) ** 2) / (2 * L * L)) + 1e-10 * np.eye(d)
    return u, np.linalg.cholesky(k)


UX, LX = axis(DX, W)
UY, LY = axis(DY, H)


def features(pts):
    out = []
    for x, y in pts:
        fx = np.linalg.solve(LX, np.exp(-((UX - x) ** 2) / (2 * L * L)))
        fy = np.linalg.solve(LY, np.exp(-((UY - y) ** 2) / (2 * L * L)))
        out.append(np.sqrt(S2) * np.kron(fx, fy))
    return np.array(out)


rng = np.random.default_rng(31)
centres = [(17.6, 11.2), (20.8, 11.2), (40.0, 30.4), (59.2, 43.2)]
points = []
for cx, cy in centres:
    for j in range(-2, 3):
        for i in range(-2, 3):
            x, y = cx + i * PIXEL, cy + j * PIXEL
            v = 0.4 + 0.2 * np.sin(x / 15.0) * np.cos(y / 10.0) + SIGMA * rng.standard_normal()
            points.append((round(x, 6), round(y, 6), round(float(v), 6)))
P = np.array(points)
y = P[:, 2]
phi = features(P[:, :2])
a = np.eye(DX * DY) + phi.T @ phi / SIGMA**2
tests = [(18.0, 11.0), (19.5, 12.0), (40.0, 31.0), (45.0, 35.0), (70.0, 10.0), (5.0, 55.0)]
pt = features(tests)
n = len(y)
s = phi @ phi.T + SIGMA**2 * np.eye(n)
ones = np.ones(n)
gls = float(ones @ np.linalg.solve(s, y) / (ones @ np.linalg.solve(s, ones)))
gls = min(max(gls, y.min()), y.max())
spread = float(np.mean((y - gls) ** 2))
lam2 = min(1.0, max(spread - SIGMA**2, SIGMA**2) / S2)

info = float(ones @ np.linalg.solve(s, ones))
# The field's change per unit of the mean: 1 - Phi_T A^-1 Phi^T 1 / sigma^2.
h = 1.0 - pt @ np.linalg.solve(a, phi.T @ ones) / SIGMA**2

cases = {}
for name, m, scale2, unknown in [("as_built", M0, 1.0, False), ("gls", gls, 1.0, True),
                                 ("bounded", gls, lam2, True)]:
    mu = m + pt @ np.linalg.solve(a, phi.T @ (y - m) / SIGMA**2)
    cov = scale2 * pt @ np.linalg.solve(a, pt.T)
    if unknown:
        # Universal kriging: the mean unknown under a flat prior adds h h^T / info.
        cov = cov + scale2 * np.outer(h, h) / info
    cases[name] = {
        "prior_mean": m,
        "scale": float(np.sqrt(scale2)),
        "mean_sd": float(np.sqrt(scale2 / info)) if unknown else 0.0,
        "mean": mu.tolist(),
        "cov": cov.tolist(),
    }

json.dump(
    {
        "settings": {"lengthscale_m": L, "signal_var": S2, "noise_sd": SIGMA,
                     "prior_mean": M0, "width_m": W, "height_m": H,
                     "features_x": DX, "features_y": DY},
        "points": points,
        "tests": tests,
        "priors": cases,
    },
    open(OUT / "posterior.json", "w"),
    indent=1,
)
print("gls", gls, "scale", np.sqrt(lam2))
