"""Type stub of qipp's native module (the CLI's engine; see qipp/__init__.py).

Settings are the CLI's flags (``["--robots=4"]``); arrays cross as bytes of native
float64 in raster order (x fastest, y from 0 up). Every error is a ``ValueError`` with
the CLI's one-line message.
"""

from typing import Callable, List, Optional, Tuple

__version__: str

# (float64 bytes, rows, cols, stored as float32, name): a grid, row 0 at the top.
Grid = Tuple[bytes, int, int, bool, str]

def run_json(flags: List[str], grid: Optional[Grid] = None) -> str:
    """RUN.json's text of ``qipp run FLAGS`` (over ``grid`` instead of --dataset)."""

def load(flags: List[str], grid: Optional[Grid] = None) -> Tuple[bytes, int, int, str, str]:
    """The field a mission flies over: (values, nx, ny, name, source)."""

def gp_map(flags: List[str], x: bytes, y: bytes, values: bytes) -> Tuple[int, int, bytes, bytes]:
    """``qipp map FLAGS``: (nx, ny, mean, variance)."""

def quantiles(values: bytes, q: str) -> List[Tuple[float, float, float]]:
    """``qipp quantiles``: [(q, value, standard error)]."""

def datasets() -> List[Tuple[str, str]]:
    """The built-in datasets: [(name, description)]."""

def study(
    flags: List[str],
    spec: Optional[Tuple[str, str]] = None,
    progress: Optional[Callable[[int, int], None]] = None,
) -> str:
    """Runs ``qipp study FLAGS`` (spec = (name, TOML text)); returns its folder.
    Ctrl-C stops it cleanly (journal kept) and raises KeyboardInterrupt."""

def stats(
    runs: str,
    experiment: str,
    axis: str,
    pairs: List[Tuple[str, str]],
    by: List[str],
    filter: List[Tuple[str, List[str]]],
    cells: bool,
    name: Optional[str] = None,
) -> str:
    """stats.csv's text of one comparison over a runs.csv text."""
