"""qipp.study and qipp.stats against `qipp study`: the same rows and tests, resumable,
stopped cleanly by Ctrl-C."""

from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import wilcoxon

import qipp
from conftest import cli_error, read_csv

SPEC = textwrap.dedent(
    """\
    name = "py-small"
    seeds = 2
    datasets = ["synthetic-A"]
    [fixed]
    budget = 3
    queries = 10
    [axes]
    robots = [1, 2]
    variance_weight = [0.001, 0.01]
    [[compare]]
    axis = "variance_weight"
    pairs = [[0.01, 0.001]]
    by = ["robots"]
    """
)


def without_wall_time(path: Path) -> list:
    """runs.csv's rows less the plan_ms_median column (wall time)."""
    rows = list(csv.reader(io.StringIO(path.read_text())))
    col = rows[0].index("plan_ms_median")
    return [r[:col] + r[col + 1 :] for r in rows]


@pytest.fixture(scope="module")
def cli_study(tmp_path_factory, qipp_bin):
    d = tmp_path_factory.mktemp("cli")
    (d / "small.toml").write_text(SPEC)
    subprocess.run(
        [str(qipp_bin), "study", "--spec", str(d / "small.toml"), "--out", str(d / "out"), "--jobs", "1", "--no-figures"],
        check=True,
        capture_output=True,
    )
    return d


def test_study_rows_are_the_cli_runs_csv(cli_study, tmp_path):
    seen = []
    df = qipp.study(SPEC, out=tmp_path / "py", jobs=2, progress=lambda d, t: seen.append((d, t)))
    assert without_wall_time(tmp_path / "py" / "runs.csv") == without_wall_time(cli_study / "out" / "runs.csv")
    want = read_csv(cli_study / "out" / "runs.csv")
    assert list(df.columns) == list(want.columns)
    assert len(df) == 8
    assert df["rmse"].tolist() == want["rmse"].tolist()  # bit for bit
    assert seen[-1] == (8, 8)
    assert (tmp_path / "py" / "report.md").exists()


def test_study_resumes_from_its_folder(tmp_path):
    first = qipp.study(SPEC, out=tmp_path, jobs=1, progress=False)
    seen = []
    again = qipp.study(SPEC, out=tmp_path, jobs=1, progress=lambda d, t: seen.append((d, t)))
    assert seen == [(0, 0)], "nothing left to run"
    pd.testing.assert_frame_equal(first, again)


def test_study_from_a_spec_file_without_a_folder(cli_study):
    df = qipp.study(cli_study / "small.toml", seeds=1, progress=False)
    assert len(df) == 4 and set(df["seed"]) == {0}
    full = read_csv(cli_study / "out" / "runs.csv")
    mine = full[full["seed"] == 0].reset_index(drop=True)
    assert df["rmse"].tolist() == mine["rmse"].tolist()


def test_stats_is_the_study_stats_csv_and_scipy(cli_study):
    runs = read_csv(cli_study / "out" / "runs.csv")
    got = qipp.stats(runs, "variance_weight", [(0.01, 0.001)], by=["robots"])
    want = read_csv(cli_study / "out" / "stats.csv", keep_default_na=False, na_values=[""])
    pd.testing.assert_frame_equal(got, want)
    # The pooled p-value, independently: scipy over the pairs made in pandas.
    keys = ["dataset", "quantiles", "robots", "budget", "seed"]
    keys = [k for k in keys if k in runs]
    wide = runs.pivot_table(index=keys, columns="variance_weight", values="rmse")
    p = wilcoxon(wide[0.01], wide[0.001], alternative="greater").pvalue
    assert got.loc[got["robots"] == "all", "p_value"].iloc[0] == pytest.approx(p, rel=1e-12)


def test_stats_errors(cli_study):
    runs = read_csv(cli_study / "out" / "runs.csv")
    with pytest.raises(ValueError, match="no setting spread in the runs"):
        qipp.stats(runs, "spread", [(0, 1)])
    with pytest.raises(ValueError, match="no pair to compare"):
        qipp.stats(runs, "robots", [])
    with pytest.raises(ValueError, match="columns"):
        qipp.stats(runs.drop(columns=["seed"]), "robots", [(1, 2)])
    with pytest.raises(ValueError, match="name one"):
        qipp.stats(pd.concat([runs, runs.assign(experiment="other")]), "robots", [(1, 2)])


def test_study_errors_are_the_cli_messages(cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SPEC.replace("robots = [1, 2]", "robots = [1, 20]"))
    want = cli_error(cli("study", "--spec", str(bad), "--out", str(tmp_path / "o"), check=False))
    with pytest.raises(ValueError) as e:
        qipp.study(bad, out=tmp_path / "o2", progress=False)
    assert str(e.value) == want and "robots" in want
    with pytest.raises(ValueError, match=r"spec:8: .*--robots 20"):
        qipp.study(SPEC.replace("robots = [1, 2]", "robots = [1, 20]"), progress=False)
    with pytest.raises(ValueError, match="--seeds 0: at least one seed"):
        qipp.study(SPEC, seeds=0)
    with pytest.raises(ValueError, match="--jobs 0: at least one worker"):
        qipp.study(SPEC, jobs=0)
    with pytest.raises(ValueError, match="unexpected argument '--robts'"):
        qipp.study(SPEC, robts=3)
    qipp.study(SPEC, out=tmp_path / "one", seeds=1, progress=False)
    with pytest.raises(ValueError, match="another study"):
        qipp.study(SPEC, out=tmp_path / "one", seeds=2, progress=False)


STOPPED = """
import sys, qipp
spec = open(sys.argv[1]).read()
qipp.study(spec, out=sys.argv[2], jobs=1, progress=lambda d, t: print(d, t, flush=True))
"""


def test_ctrl_c_stops_a_study_with_its_journal_intact(tmp_path):
    spec = SPEC.replace("seeds = 2", "seeds = 6").replace("budget = 3", "budget = 6")
    (tmp_path / "spec.toml").write_text(spec)
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-c", STOPPED, str(tmp_path / "spec.toml"), str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Wait for two finished missions, then Ctrl-C.
    for line in p.stdout:
        if int(line.split()[0]) >= 2:
            break
    p.send_signal(signal.SIGINT)
    start = time.monotonic()
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0 and "KeyboardInterrupt" in err, err
    assert time.monotonic() - start < 30
    journal = (out / "journal.csv").read_text()
    assert journal.endswith("\n")
    lines = journal.splitlines()
    assert 2 <= len(lines) < 24, "stopped before the end, nothing lost"
    assert all(len(next(csv.reader([l]))) == len(next(csv.reader([lines[0]]))) for l in lines)
    assert not (out / "runs.csv").exists()
    # Run again: it finishes what is left, and the rows are those of an unbroken run.
    seen = []
    df = qipp.study(spec, out=out, jobs=2, progress=lambda d, t: seen.append((d, t)))
    assert seen[-1][1] == 24 - len(lines)
    whole = qipp.study(spec, out=tmp_path / "whole", jobs=2, progress=False)
    assert without_wall_time(out / "runs.csv") == without_wall_time(tmp_path / "whole" / "runs.csv")
    assert df["rmse"].tolist() == whole["rmse"].tolist()
