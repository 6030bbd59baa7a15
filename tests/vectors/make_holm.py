"""Reference values for `qipp_sim::stats::holm_adjust`: Holm's step-down adjustment by
statsmodels (`multipletests(p, method="holm")`). Writes holm.json beside this script.

    pip install statsmodels numpy && python3 tests/vectors/make_holm.py
"""
import json
import os
import struct

import numpy as np
import statsmodels
from statsmodels.stats.multitest import multipletests

def bits(x):
    """IEEE-754 bits as hex, as the other vector files store floats."""
    return format(struct.unpack("<Q", struct.pack("<d", float(x)))[0], "016x")


rng = np.random.default_rng(20261213)
cases = [
    [0.01, 0.04, 0.03, 0.005],  # worked by hand: 0.03, 0.06, 0.06, 0.02
    [0.049, 0.84, 0.66, 0.94, 0.22, 0.14, 0.89, 0.65],
    [0.5],
    [0.2, 0.2, 0.2],  # ties
    [1e-6, 0.9, 0.3, 0.3, 0.02, 0.7],
]
cases += [list(rng.uniform(0, 1, size=n) ** 3) for n in (2, 5, 9, 16, 40)]
out = {
    "statsmodels": statsmodels.__version__,
    "cases": [
        {
            "p": [bits(x) for x in c],
            "adjusted": [bits(x) for x in multipletests(c, method="holm")[1]],
        }
        for c in cases
    ],
}
path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "holm.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1)
print("wrote", path)
