"""qipp.gp_map against `qipp map`, qipp.quantiles against numpy, scipy and `qipp quantiles`."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats.mstats import mjci

import qipp
from conftest import cli_error


def flight(n: int = 60, seed: int = 4, w: float = 80, h: float = 60):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, w, n), rng.uniform(0, h, n)
    v = np.sin(x / 9) + 0.5 * np.cos(y / 7)
    v[::11] = np.nan  # no-data pixels are skipped
    return x, y, v


def cli_map(cli, tmp_path, x, y, v, *flags):
    obs, out = tmp_path / "obs.csv", tmp_path / "map.csv"
    with open(obs, "w") as f:
        f.write("x,y,value\n")
        for row in zip(x, y, v):
            f.write(",".join(repr(float(t)) for t in row) + "\n")
    cli("map", "--obs", str(obs), "--out", str(out), *flags)
    return np.loadtxt(out, delimiter=",", skiprows=1)


@pytest.mark.parametrize(
    "settings,flags",
    [
        ({}, []),
        ({"raster": "40x30", "lengthscale": 8.0, "noise": 0.1}, ["--raster=40x30", "--lengthscale=8", "--noise=0.1"]),
        ({"raster": "20x15", "model": "exact"}, ["--raster=20x15", "--model=exact"]),
        ({"workspace": "200x100", "raster": "50x25"}, ["--workspace=200x100", "--raster=50x25"]),
    ],
)
def test_gp_map_is_qipp_map_bit_for_bit(cli, tmp_path, settings, flags):
    w, h = (200, 100) if "workspace" in settings else (80, 60)
    x, y, v = flight(w=w, h=h)
    mean, var = qipp.gp_map(x, y, v, **settings)
    csv = cli_map(cli, tmp_path, x, y, v, *flags)
    ny, nx = mean.shape
    assert csv.shape[0] == nx * ny
    # The CLI's rows: x fastest, y from 0 up; the arrays: row 0 at the top.
    np.testing.assert_array_equal(mean[::-1].ravel(), csv[:, 2])
    np.testing.assert_array_equal(var[::-1].ravel(), csv[:, 3])
    np.testing.assert_array_equal(np.tile((np.arange(nx) + 0.5) * w / nx, ny), csv[:, 0])
    assert np.all(var > 0) and np.all(np.isfinite(mean))


def test_gp_map_row_zero_is_the_top():
    mean, var = qipp.gp_map([5.5], [59.0], [1.0], raster="20x15")
    r, c = np.unravel_index(np.argmax(mean), mean.shape)
    assert (r, c) == (0, 1)
    assert np.argmin(var) == np.argmax(mean)


@pytest.mark.parametrize(
    "args,settings,flags,csv",
    [
        (([100.0], [10.0], [1.0]), {}, [], "100,10,1\n"),
        (([1.0], [1.0], [1.0]), {"workspace": "80by60"}, ["--workspace=80by60"], "1,1,1\n"),
        (([1.0], [1.0], [1.0]), {"raster": "0x5"}, ["--raster=0x5"], "1,1,1\n"),
        (([1.0], [1.0], [1.0]), {"window": "5x5"}, ["--window=5x5"], "1,1,1\n"),
        (([1.0], [1.0], [1.0]), {"lengthscale": -1}, ["--lengthscale=-1"], "1,1,1\n"),
        (([1.0], [1.0], [1.0]), {"modle": "exact"}, ["--modle=exact"], "1,1,1\n"),
    ],
)
def test_gp_map_errors_are_the_cli_messages(cli, tmp_path, args, settings, flags, csv):
    obs = tmp_path / "obs.csv"
    obs.write_text("x,y,value\n" + csv)
    want = cli_error(cli("map", "--obs", str(obs), "--out", str(tmp_path / "m.csv"), *flags, check=False))
    with pytest.raises(ValueError) as e:
        qipp.gp_map(*args, **settings)
    # The CLI names the file's line, the package the observation.
    assert str(e.value) == want.replace(f"{obs}:2", "observation[0]")


def test_gp_map_bad_arrays():
    with pytest.raises(ValueError, match="differ in length"):
        qipp.gp_map([1.0, 2.0], [1.0], [1.0])
    with pytest.raises(ValueError, match=r"observation\[1\]: x and y must be finite"):
        qipp.gp_map([1.0, np.nan], [1.0, 2.0], [1.0, 2.0])
    with pytest.raises(ValueError, match=r"observation\[0\]: value is infinite"):
        qipp.gp_map([1.0], [1.0], [np.inf])
    with pytest.raises(ValueError, match="want a 1-D array"):
        qipp.gp_map([[1.0]], [[1.0]], [[1.0]])


@pytest.mark.parametrize("n,seed", [(7, 0), (40, 1), (333, 2)])
def test_quantiles_are_numpy_and_scipy(n, seed):
    rng = np.random.default_rng(seed)
    v = rng.lognormal(size=n)
    q = [0.05, 0.25, 0.5, 0.75, 0.95]
    values, se = qipp.quantiles(v, q)
    np.testing.assert_allclose(values, np.quantile(v, q), rtol=1e-14, atol=0)
    want = mjci(v, prob=q)
    # Where scipy has no answer (m <= 1 or m >= n), qipp's documented limit: 0.
    np.testing.assert_allclose(se, np.where(np.isnan(want), 0.0, want), rtol=1e-9, atol=1e-15)
    assert np.isnan(want).any() == (n == 7)


def test_quantiles_skip_nan_and_take_any_shape(cli, tmp_path):
    v = np.arange(20.0).reshape(4, 5) ** 1.5
    v[1, 2] = np.nan
    values, se = qipp.quantiles(v, "quartiles")
    data = v[~np.isnan(v)]
    np.testing.assert_allclose(values, np.quantile(data, [0.25, 0.5, 0.75]), rtol=1e-14)
    f = tmp_path / "v.txt"
    f.write_text("\n".join(repr(float(t)) for t in v.ravel()) + "\n")
    rows = [line.split(",") for line in cli("quantiles", "--values", str(f)).stdout.split()[1:]]
    assert [float(r[1]) for r in rows] == list(values)
    assert [float(r[2]) for r in rows] == list(se)


@pytest.mark.parametrize(
    "values,q,match",
    [
        ([1.0, np.inf], [0.5], r"values\[1\]: value is infinite"),
        ([], [0.5], "values: no values"),
        ([np.nan, np.nan], [0.5], "every value is nan"),
        ([1.0, 2.0], [1.5], r"--quantiles/--q: 1.5 is outside \(0, 1\)"),
        ([1.0, 2.0], "median", "--quantiles/--q: 'median' is not a number"),
    ],
)
def test_quantiles_errors(values, q, match):
    with pytest.raises(ValueError, match=match):
        qipp.quantiles(values, q)


def test_datasets_are_the_cli_list(cli):
    names = [line.split(",")[0] for line in cli("datasets").stdout.splitlines()[1:]]
    assert list(qipp.datasets()["name"]) == names
    assert "st-clair" in names


def test_the_quickstart_example_runs_in_under_a_minute():
    import subprocess
    import sys
    import time
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "quickstart.py"
    start = time.monotonic()
    p = subprocess.run([sys.executable, str(example)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert time.monotonic() - start < 60
    assert "rmse" in p.stdout and "p_value" in p.stdout
