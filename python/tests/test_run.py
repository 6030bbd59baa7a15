"""qipp.run and qipp.load against `qipp run`: the same RUN.json, the same errors."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import qipp
from conftest import cli_error


def without_wall_times(run: dict) -> dict:
    """RUN.json less its wall times (each drone's `plan_ms`)."""
    run = json.loads(json.dumps(run))
    for r in run["robots"]:
        r.pop("plan_ms")
    return run


def cli_run(cli, tmp_path, *flags: str) -> dict:
    out = tmp_path / "RUN.json"
    cli("run", *flags, "--out", str(out))
    return json.loads(out.read_text())


CASES = [
    ({}, []),
    (
        {"robots": 3, "comm": "full", "seed": 7, "budget": 4, "quantiles": [0.1, 0.5, 0.9]},
        ["--robots", "3", "--comm", "full", "--seed", "7", "--budget", "4", "--quantiles", "0.1,0.5,0.9"],
    ),
    (
        {"dataset": "st-clair", "robots": 2, "budget": 5, "dropout": ["1@3"], "planner": "random", "start_image": True},
        ["--dataset", "st-clair", "--robots", "2", "--budget", "5", "--dropout", "1@3", "--planner", "random", "--start-image"],
    ),
    (
        {"dataset": "synthetic:5", "queries": 20, "variance_weight": 0.1, "lengthscale": 9.5, "budget": 3},
        ["--dataset", "synthetic:5", "--queries", "20", "--variance-weight", "0.1", "--lengthscale", "9.5", "--budget", "3"],
    ),
]


@pytest.mark.parametrize("settings,flags", CASES)
def test_run_is_the_cli_run_json_bit_for_bit(cli, tmp_path, settings, flags):
    got = qipp.run(**settings)
    want = cli_run(cli, tmp_path, *flags)
    assert without_wall_times(got) == without_wall_times(want)
    assert got["rmse"] == want["rmse"] and got["rmse"] > 0


def test_run_out_writes_what_it_returns(tmp_path):
    out = tmp_path / "run.json"
    got = qipp.run(budget=3, out=out)
    assert without_wall_times(json.loads(out.read_text())) == without_wall_times(got)


def test_run_is_the_same_twice():
    a, b = qipp.run(robots=2, budget=4, seed=11), qipp.run(robots=2, budget=4, seed=11)
    assert without_wall_times(a) == without_wall_times(b)


def lake_with_shore(rows: int, cols: int, dtype=np.float64) -> np.ndarray:
    """A smooth field with a NaN shore in one corner."""
    r, c = np.mgrid[0:rows, 0:cols]
    f = np.sin(r / 7.0) + np.cos(c / 5.0) + 0.01 * r * c / (rows * cols)
    f[(r < rows // 3) & (c < cols // 4)] = np.nan
    return f.astype(dtype)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_run_on_an_array_with_nan_is_the_cli_on_the_same_npy(cli, tmp_path, dtype):
    field = lake_with_shore(40, 70, dtype)
    field[5, 60] = -9999.0
    path = tmp_path / "lake.npy"
    np.save(path, field)
    got = qipp.run(field=field, robots=2, budget=4, nodata=-9999)
    want = cli_run(cli, tmp_path, "--dataset", str(path), "--robots", "2", "--budget", "4", "--nodata=-9999")
    for key in ("dataset", "field", "source"):
        assert got["settings"].pop(key) != want["settings"].pop(key)
    assert without_wall_times(got) == without_wall_times(want)


def test_load_is_the_field_the_mission_flies(cli, tmp_path):
    field = lake_with_shore(125, 125)
    seen = qipp.load(field=field, normalise="none")
    # Same size, stretched: the raster is the array itself, NaN where it has no data.
    np.testing.assert_array_equal(seen, field)
    minmax = qipp.load(field=field)
    lo, hi = np.nanmin(field), np.nanmax(field)
    np.testing.assert_allclose(minmax, (field - lo) / (hi - lo), rtol=0, atol=1e-15)
    st = qipp.load("st-clair")
    assert st.shape == (125, 125) and np.nanmin(st) == 0 and np.nanmax(st) == 1
    assert np.isnan(st).any() and not np.isnan(st).all()


def test_load_fits_by_nearest_neighbour_row_zero_at_the_top():
    field = np.arange(6 * 9, dtype=np.float64).reshape(6, 9)
    seen = qipp.load(field=field, normalise="none", workspace="80x60", raster="50x25", grid="25x25")
    # The documented rule, in numpy: target pixel t of m takes source floor((t + 0.5) n / m).
    rows = ((2 * np.arange(25) + 1) * 6) // (2 * 25)
    cols = ((2 * np.arange(50) + 1) * 9) // (2 * 50)
    np.testing.assert_array_equal(seen, field[np.ix_(rows, cols)])


def test_load_of_a_larger_lake():
    a = qipp.load("synthetic-B", workspace="160x120")
    assert a.shape == (250, 250)


BAD_RUNS = [
    ({"robots": 20}, ["--robots", "20"]),
    ({"robots": 0}, ["--robots", "0"]),
    ({"budget": 0}, ["--budget", "0"]),
    ({"spread": 2}, ["--spread", "2"]),
    ({"comm": "radio"}, ["--comm", "radio"]),
    ({"robts": 2}, ["--robts", "2"]),
    ({"quantiles": [0.5, 1.5]}, ["--quantiles", "0.5,1.5"]),
    ({"dataset": "no-such-lake"}, ["--dataset", "no-such-lake"]),
    ({"dataset": "missing.npy"}, ["--dataset", "missing.npy"]),
    ({"dataset": "st-clair", "nodata": 3}, ["--dataset", "st-clair", "--nodata", "3"]),
    ({"workspace": "80by60"}, ["--workspace", "80by60"]),
    ({"discount": 1.5}, ["--discount", "1.5"]),
    ({"dropout": ["5@2"], "robots": 2}, ["--dropout", "5@2", "--robots", "2"]),
    ({"blackout": "8-3"}, ["--blackout", "8-3"]),
    ({"fit": "squash"}, ["--fit", "squash"]),
    ({"model": "exact", "objective": "measured"}, ["--model", "exact", "--objective", "measured"]),
]


@pytest.mark.parametrize("settings,flags", BAD_RUNS)
def test_a_bad_setting_raises_value_error_with_the_cli_message(cli, settings, flags):
    with pytest.raises(ValueError) as e:
        qipp.run(**settings)
    assert str(e.value) == cli_error(cli("run", *flags, check=False))


def test_bad_fields_raise_value_error():
    with pytest.raises(ValueError, match="dataset or field, not both"):
        qipp.run(dataset="st-clair", field=np.ones((3, 3)))
    with pytest.raises(ValueError, match="want a 2-D array"):
        qipp.run(field=np.ones(9))
    with pytest.raises(ValueError, match="want numbers"):
        qipp.run(field=np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(ValueError, match="no data pixels"):
        qipp.run(field=np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="constant field"):
        qipp.run(field=np.ones((4, 4)))
    with pytest.raises(ValueError, match="band applies to files only"):
        qipp.load(field=np.eye(4), band=1)
    with pytest.raises(ValueError, match="a value is required for '--robots"):
        qipp.run(robots=True)
    with pytest.raises(ValueError, match="unexpected value '3' for '--start-image'"):
        qipp.run(start_image=3)


def test_run_releases_the_gil():
    import threading

    done = threading.Event()
    t = threading.Thread(target=lambda: (qipp.run(robots=4, dataset="st-clair"), done.set()))
    ticks = 0
    t.start()
    # Python code runs here while the mission flies in the other thread.
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    assert ticks >= 20, ticks
