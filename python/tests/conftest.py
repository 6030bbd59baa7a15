"""Shared fixtures: the `qipp` CLI binary the package is checked against."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def qipp_bin() -> Path:
    """The CLI: $QIPP_BIN, else built by cargo (it reports the binary's path)."""
    given = os.environ.get("QIPP_BIN")
    if given:
        return Path(given)
    out = subprocess.run(
        ["cargo", "build", "-q", "-p", "qipp-sim", "--bin", "qipp", "--message-format=json"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable"):
            if msg["target"]["name"] == "qipp":
                return Path(msg["executable"])
    raise RuntimeError("cargo built no qipp binary")


@pytest.fixture
def cli(qipp_bin):
    """Runs `qipp ARGS`; returns the completed process (text)."""

    def run(*args: str, check: bool = True) -> subprocess.CompletedProcess:
        p = subprocess.run([str(qipp_bin), *args], capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"qipp {' '.join(args)}: {p.stderr}")
        return p

    return run


def cli_error(p: subprocess.CompletedProcess) -> str:
    """The CLI's one-line message, without its `qipp: [error: ]` prefix."""
    assert p.returncode != 0, p.stdout
    line = p.stderr.strip().splitlines()[-1]
    for prefix in ("qipp: error: ", "qipp: "):
        if line.startswith(prefix):
            return line[len(prefix):]
    return line


def read_csv(source, **options) -> pd.DataFrame:
    """A CSV read back to the bits written (pandas before 3 needs asking)."""
    if int(pd.__version__.split(".")[0]) < 3:
        options["float_precision"] = "round_trip"
    return pd.read_csv(source, **options)
