#!/usr/bin/env python3
"""Make the built-in real field `lake-st-clair-hs.npy` from NOAA GLERL's GLCFS output.

Source: `nc/c201923412.out1_4.nc` as shipped in Debian's package `r-cran-stars`
(`apt-get install -y r-cran-stars`; `dpkg -L r-cran-stars | grep out1_4`), a netCDF-3
file holding one hourly time step of the Great Lakes Coastal Forecasting System over
Lake St. Clair (500 m grid, 90 x 87 cells).

The exact slice written:
  * variable `wvh` (significant wave height, metres), time index 0 of 1
    (time = 1566482400 s = 2019-08-22 14:00 UTC);
  * `missing_value` -99999 (land) -> NaN;
  * rows flipped so that row 0 is the NORTHERNMOST row (the netCDF's row 0 is the
    southernmost, lat 42.295 N): the file reads like an image, top = north, which is what
    `qipp_sim::dataset::fit` expects (file row 0 goes to the top, max y, of the workspace);
  * cropped to the bounding box of the water cells (all-land outer rows/columns dropped);
  * stored as little-endian float32, C order, NumPy format version 1.0.

Needs only numpy and scipy (scipy.io.netcdf_file reads netCDF-3). Run from anywhere:
    python3 host-sim/data/make_builtin.py [path/to/c201923412.out1_4.nc]
It prints the shape, the water fraction and the SHA-256 of input and output; NOTICE.md
records them.
"""
import hashlib
import os
import sys

import numpy as np
from scipy.io import netcdf_file

DEFAULT_SRC = "/usr/lib/R/site-library/stars/nc/c201923412.out1_4.nc"
HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "lake-st-clair-hs.npy")


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def main():
    src = sys.argv[1] if len(sys.argv) > 1 else DEFAULT_SRC
    with netcdf_file(src, "r", mmap=False) as nc:
        wvh = nc.variables["wvh"]
        missing = float(wvh._attributes["missing_value"])
        time = int(nc.variables["time"][0])
        lat = np.array(nc.variables["lat"][:], dtype=np.float64)
        field = np.array(wvh[0], dtype=np.float64)
    assert time == 1566482400, time
    assert lat[0, 0] < lat[-1, 0], "expected row 0 = south in the netCDF"
    field[field == missing] = np.nan
    field = field[::-1, :]  # row 0 = north
    water = np.isfinite(field)
    rows = np.flatnonzero(water.any(axis=1))
    cols = np.flatnonzero(water.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    field = np.ascontiguousarray(field[r0:r1, c0:c1], dtype="<f4")
    np.lib.format.write_array(open(OUT, "wb"), field, version=(1, 0), allow_pickle=False)
    d = field[np.isfinite(field)]
    print(f"source {src}\n  sha256 {sha256(src)}")
    print(f"crop rows {r0}:{r1} cols {c0}:{c1} (of the north-up 90 x 87 grid)")
    print(f"wrote {OUT}\n  shape {field.shape}, water {d.size / field.size:.3f}, "
          f"min {d.min():.4f} median {np.median(d):.4f} max {d.max():.4f} m")
    print(f"  sha256 {sha256(OUT)}  bytes {os.path.getsize(OUT)}")


if __name__ == "__main__":
    main()
