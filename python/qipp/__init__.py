"""qipp for Python: multi-drone quantile estimation over lakes.

The engine of the ``qipp`` command line, as functions on numpy arrays and pandas
frames. Every setting is a keyword argument named as the CLI's flag with ``_`` for
``-`` (``robots=4``, ``variance_weight=0.01``, ``budget_type="shared"``); it takes
the value the flag takes (a number, or the flag's text) and means what the flag means,
with the flag's default when not given (``qipp run --help`` lists them: the paper's).
A switch (``start_image``, ``eager_rewards``) takes ``True``; a repeatable flag
(``dropout``, ``reboot``) a list. A bad setting raises ``ValueError`` with the CLI's
message.

2-D arrays (fields and maps) are images of the lake: ``a[r, c]`` is the pixel whose
centre is at ``x = (c + 0.5) W / nx``, ``y = H - (r + 0.5) H / ny`` metres (row 0 at the
top, the lake's north, as in a dataset file and ``matplotlib.pyplot.imshow``).
"""

from __future__ import annotations

import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import pandas as pd

from . import _qipp

__version__: str = _qipp.__version__

__all__ = ["run", "study", "stats", "gp_map", "quantiles", "datasets", "load"]

#: Flags given once per value (``dropout=["1@5", "2@7"]``).
_REPEATED = ("dropout", "reboot")


def _flag_value(v: Any) -> str:
    """A setting's value as the flag's text."""
    if isinstance(v, (str, os.PathLike)):
        return os.fspath(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return ",".join(_flag_value(x) for x in v)
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def _flags(settings: Dict[str, Any]) -> List[str]:
    """Keyword settings as the CLI's flags (None: the flag's default)."""
    out: List[str] = []
    for name, v in settings.items():
        flag = "--" + name.replace("_", "-")
        if v is None or v is False:
            continue
        if v is True:
            out.append(flag)
        elif name in _REPEATED and isinstance(v, (list, tuple)):
            out += [f"{flag}={_flag_value(x)}" for x in v]
        else:
            out.append(f"{flag}={_flag_value(v)}")
    return out


def _grid(field: Any, what: str = "field") -> Tuple[bytes, int, int, bool, str]:
    """A 2-D array (NaN = no data) as the native module's grid."""
    a = np.asarray(field)
    if a.ndim != 2:
        raise ValueError(f"{what}: want a 2-D array (rows x columns), got shape {a.shape}")
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{what}: want numbers (float or integer), got dtype {a.dtype}")
    rows, cols = a.shape
    values = np.ascontiguousarray(a, dtype=np.float64)
    return (values.tobytes(), rows, cols, a.dtype == np.float32, "array")


def _source(
    dataset: Any, field: Any, settings: Dict[str, Any]
) -> Tuple[List[str], Optional[Tuple[bytes, int, int, bool, str]]]:
    """The flags and grid of a mission's ``dataset`` or ``field`` and its settings."""
    if dataset is not None and field is not None:
        raise ValueError("give dataset or field, not both")
    flags = _flags(settings)
    if dataset is not None:
        flags = [f"--dataset={os.fspath(dataset)}"] + flags
    return flags, None if field is None else _grid(field)


def _image(values: bytes, nx: int, ny: int) -> np.ndarray:
    """Raster-order bytes (x fastest, y from 0 up) as an image (row 0 at the top)."""
    a = np.frombuffer(values, dtype=np.float64).reshape(ny, nx)
    return np.ascontiguousarray(a[::-1])


def run(
    dataset: Optional[Union[str, os.PathLike]] = None,
    field: Optional[np.ndarray] = None,
    **settings: Any,
) -> Dict[str, Any]:
    """Fly one mission; return what ``qipp run --out RUN.json`` writes, as a dict.

    ``dataset``: a built-in name (``datasets()``) or a .npy/.tif/.png file
    (default ``"synthetic-A"``); or ``field``: a 2-D array (NaN, inf = no data), row 0
    at the top of the lake, read as a file is (fitted onto the raster by
    ``fit="stretch"``, normalised by ``normalise="minmax"``, ``nodata`` also no data).
    ``settings``: any ``qipp run`` flag, e.g. ``robots=4`` (team size, default 1),
    ``budget=15`` (steps), ``comm="stochastic"``, ``seed=0``, ``workspace="80x60"``
    (metres), ``quantiles="quartiles"`` (or a list such as ``[0.1, 0.5, 0.9]``),
    ``out="run.json"`` (also write the file). The dict equals ``json.load`` of the
    CLI's RUN.json for the same settings, bit for bit (the wall times ``plan_ms``
    aside). The GIL is released while it flies.
    """
    flags, grid = _source(dataset, field, settings)
    return json.loads(_qipp.run_json(flags, grid))


def load(
    dataset: Optional[Union[str, os.PathLike]] = None,
    field: Optional[np.ndarray] = None,
    **settings: Any,
) -> np.ndarray:
    """The field a mission flies over, as qipp sees it: a 2-D array (NaN = no data).

    ``dataset`` (default ``"synthetic-A"``) or ``field`` as for ``run``, fitted onto the
    lake's raster and normalised. Settings: ``qipp run``'s dataset and lake flags:
    ``band``, ``channel``, ``nodata``, ``fit="stretch"``, ``normalise="minmax"``,
    ``workspace="80x60"`` (metres), ``grid``, ``raster`` (default 5 x 5 pixels a cell:
    125 x 125). Shape ``(ny, nx)``, row 0 at the top.
    """
    flags, grid = _source(dataset, field, settings)
    values, nx, ny, _, _ = _qipp.load(flags, grid)
    return _image(values, nx, ny)


def _column(v: Any, what: str) -> bytes:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{what}: want a 1-D array, got shape {a.shape}")
    return np.ascontiguousarray(a).tobytes()


def gp_map(x: Any, y: Any, values: Any, **settings: Any) -> Tuple[np.ndarray, np.ndarray]:
    """The GP map of observations: ``(mean, variance)``, what ``qipp map`` writes.

    ``x``, ``y``: metres (inside the workspace), ``values``: the measurements (NaN = no
    data), 1-D arrays of one length. Settings: ``qipp map``'s flags:
    ``workspace="80x60"`` (metres), ``raster`` (default the paper's 0.64 m x 0.48 m
    pixel: 125 x 125), ``window="80x60"`` (metres; larger lakes are mapped window by
    window), ``model="sparse"`` (or ``"exact"``), ``lengthscale=12.0`` (metres),
    ``signal_var=1.0``, ``noise=0.05``, ``prior_mean=0.0``. Both arrays have shape
    ``(ny, nx)``, row 0 at the top; the values equal ``qipp map``'s bit for bit.
    """
    nx, ny, mean, var = _qipp.gp_map(
        _flags(settings), _column(x, "x"), _column(y, "y"), _column(values, "values")
    )
    return _image(mean, nx, ny), _image(var, nx, ny)


def quantiles(
    values: Any, q: Union[str, Sequence[float]] = (0.25, 0.5, 0.75)
) -> Tuple[np.ndarray, np.ndarray]:
    """Quantiles and their Maritz-Jarrett standard errors: ``(values, standard_errors)``.

    ``values``: numbers of any shape (NaN = no data, skipped; inf is an error). ``q``:
    probabilities in (0, 1), a list or the CLI's text (``"0.1,0.5"``, ``"quartiles"``,
    ``"extrema"``). The quantiles are numpy's ``linear`` ones (``numpy.quantile``), the
    errors ``scipy.stats.mstats.mjci``'s (0 where scipy gives NaN: the rank
    ``m = floor(p n + 0.5)`` is 1 or less, or n or more); as ``qipp quantiles`` prints
    them.
    """
    a = np.asarray(values, dtype=np.float64).ravel()
    text = q if isinstance(q, str) else _flag_value(list(q))
    rows = _qipp.quantiles(np.ascontiguousarray(a).tobytes(), text)
    return (
        np.array([r[1] for r in rows], dtype=np.float64),
        np.array([r[2] for r in rows], dtype=np.float64),
    )


def datasets() -> pd.DataFrame:
    """The built-in datasets (``qipp datasets``): columns ``name`` and ``description``."""
    return pd.DataFrame(_qipp.datasets(), columns=["name", "description"])


def _read_csv(source: Any, **options: Any) -> pd.DataFrame:
    """A CSV of qipp's read back to the bits it wrote (pandas before 3 needs asking)."""
    if int(pd.__version__.split(".")[0]) < 3:
        options["float_precision"] = "round_trip"
    return pd.read_csv(source, keep_default_na=False, **options)


def _read_runs(path: Path) -> pd.DataFrame:
    return _read_csv(path, na_values=["NaN", "nan"])


class _Progress:
    """A study's progress on stderr: a bar redrawn in a terminal, else (a notebook, a
    log) a line every 10 % or 30 s."""

    def __init__(self) -> None:
        self.start = time.monotonic()
        self.tty = hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
        self.last_line = (-1.0, -1)

    def __call__(self, done: int, total: int) -> None:
        if total == 0:
            return
        elapsed = time.monotonic() - self.start
        frac = done / total
        eta = f"{elapsed / done * (total - done):.0f} s" if done else "?"
        text = f"{done}/{total} missions, {elapsed:.0f} s elapsed, eta {eta}"
        if self.tty:
            bar = "#" * int(40 * frac)
            sys.stderr.write(f"\r[{bar:<40}] {text}" + ("\n" if done == total else ""))
            sys.stderr.flush()
            return
        t, tenth = self.last_line
        if done == total or int(10 * frac) > tenth or elapsed - t >= 30:
            self.last_line = (elapsed, int(10 * frac))
            sys.stderr.write(f"qipp study: {text}\n")
            sys.stderr.flush()


def study(
    spec: Optional[Union[str, os.PathLike]] = None,
    out: Optional[Union[str, os.PathLike]] = None,
    seeds: Optional[int] = None,
    jobs: Optional[int] = None,
    progress: Union[bool, Callable[[int, int], None]] = True,
    **overrides: Any,
) -> pd.DataFrame:
    """Run a study; return its runs.csv as a DataFrame (one row per mission).

    ``spec``: a study spec, a path to its TOML file or its TOML text (README: Your own
    study); default the paper's Table I. ``out``: the study's folder (runs.csv,
    stats.csv, journal.csv, figures, report.md); given, the study is resumable as the
    CLI's: run it again after a stop and it runs only what is not in the journal.
    Without ``out`` it runs in a temporary folder, without figures. ``seeds``: seeds per
    setting (default the spec's); ``jobs``: worker threads (default all cores; the rows
    are the same whatever the count). ``overrides``: any other ``qipp study`` flag
    (``experiment``, ``datasets="st-clair,synthetic-B"``, ``quantiles``, ``queries=20``,
    ``no_figures=True``, ...). ``progress``: True draws a progress bar on stderr, or a
    callable ``f(done, total)``. Ctrl-C stops it cleanly: missions in flight finish
    and are journaled, then ``KeyboardInterrupt`` is raised. The GIL is released while
    it runs. Columns: experiment, dataset, quantiles, the spec's settings, seed,
    rmse, measurements, gp_rmse, plan_ms_median (wall time, milliseconds).
    """
    given: Optional[Tuple[str, str]] = None
    if spec is not None:
        text = os.fspath(spec)
        if isinstance(spec, str) and ("\n" in text or "=" in text):
            given = ("spec", text)
        else:
            overrides["spec"] = text
    flags = _flags(dict(overrides, seeds=seeds, jobs=jobs))
    report = _Progress() if progress is True else (progress or None)
    if out is not None:
        folder = _qipp.study(flags + [f"--out={os.fspath(out)}"], given, report)
        return _read_runs(Path(folder) / "runs.csv")
    with tempfile.TemporaryDirectory(prefix="qipp-study-") as tmp:
        flags = [f for f in flags if f != "--no-figures"] + ["--no-figures"]
        folder = _qipp.study(flags + [f"--out={tmp}"], given, report)
        return _read_runs(Path(folder) / "runs.csv")


def stats(
    runs: pd.DataFrame,
    axis: str,
    pairs: Sequence[Tuple[Any, Any]],
    by: Sequence[str] = (),
    where: Optional[Dict[str, Any]] = None,
    cells: bool = False,
    experiment: Optional[str] = None,
    name: Optional[str] = None,
) -> pd.DataFrame:
    """One-sided Wilcoxon signed-rank comparisons of a study's rows, as stats.csv.

    ``runs``: rows of ``study()`` (its columns unchanged; rows may be filtered).
    ``axis``: the compared setting; ``pairs``: ``(a, b)`` values of it, H1: the error
    (``rmse``) under ``b`` is lower than under ``a``; a pair is two rows that share
    every other setting, dataset, quantile set and seed. ``by``: settings also tested
    per value; ``where``: ``{setting: value or list}``, only those rows; ``cells``: also
    per dataset x quantile set; ``experiment``: whose rows (default: the only one in
    ``runs``); ``name``: the result's ``experiment`` column. p-values as
    ``scipy.stats.wilcoxon(a, b, alternative="greater")``; the same tests as the
    study's ``[[compare]]`` tables make.
    """
    if experiment is None:
        names = list(dict.fromkeys(runs["experiment"])) if "experiment" in runs else []
        if len(names) != 1:
            raise ValueError(
                f"experiment: the rows hold experiments {', '.join(map(str, names)) or 'none'}; name one"
            )
        experiment = str(names[0])
    keep = [
        (k, [_flag_value(x) for x in (v if isinstance(v, (list, tuple)) else [v])])
        for k, v in (where or {}).items()
    ]
    text = _qipp.stats(
        runs.to_csv(index=False, lineterminator="\n"),
        experiment,
        axis,
        [(_flag_value(a), _flag_value(b)) for a, b in pairs],
        list(by),
        keep,
        cells,
        name,
    )
    return _read_csv(io.StringIO(text), na_values=[""])
