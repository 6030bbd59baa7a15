"""qipp from Python in a minute: a mission, a lake of your own, a map, quantiles, a study.

    pip install ./python        # from the repository's root
    python python/examples/quickstart.py
"""

import numpy as np

import qipp

# 1. One mission on a built-in lake: the same dict as `qipp run --out RUN.json`.
run = qipp.run(dataset="st-clair", robots=4, comm="stochastic", seed=3)
print(f"st-clair, 4 drones: rmse {run['rmse']:.4f}, {run['measurements']} pixels measured")
print("  true quartiles     ", np.round(run["true_values"], 3))
print("  estimated quartiles", np.round(run["estimated_values"], 3))

# 2. Your own lake: any 2-D array, NaN where there is no water (row 0 = north).
rows, cols = np.mgrid[0:90, 0:120]
lake = np.exp(-((rows - 30) ** 2 + (cols - 80) ** 2) / 400.0) + 0.1 * np.sin(cols / 9.0)
lake[(rows > 60) & (cols < 40)] = np.nan  # a shore
seen = qipp.load(field=lake)  # as the drones see it: on the 125 x 125 raster, in [0, 1]
print(f"my lake: {seen.shape} raster, {np.isnan(seen).mean():.0%} no-data")
mine = qipp.run(field=lake, robots=2, budget=10, quantiles=[0.5, 0.9])
print(f"  2 drones, budget 10: rmse {mine['rmse']:.4f}")

# 3. A GP map from the measurements of a flight (x, y in metres), and its quantiles.
rng = np.random.default_rng(0)
x, y = rng.uniform(0, 80, 300), rng.uniform(0, 60, 300)
ny, nx = seen.shape
values = seen[((60 - y) / 60 * ny).astype(int).clip(0, ny - 1), (x / 80 * nx).astype(int).clip(0, nx - 1)]
mean, variance = qipp.gp_map(x, y, values)
q, se = qipp.quantiles(values, [0.25, 0.5, 0.75])
print(f"map {mean.shape}, mean variance {variance.mean():.4f}; quartiles {np.round(q, 3)} +- {np.round(se, 3)}")

# 4. A small study: does a larger team lower the error? (rows of runs.csv as a DataFrame)
spec = """
name = "quickstart"
seeds = 3
datasets = ["synthetic-A"]
[fixed]
budget = 5
queries = 20
[axes]
robots = [1, 3]
[[compare]]
axis = "robots"
pairs = [[1, 3]]
"""
runs = qipp.study(spec, jobs=2)
print(runs.groupby("robots")["rmse"].median())
print(qipp.stats(runs, "robots", [(1, 3)])[["a", "b", "n", "p_value"]])
