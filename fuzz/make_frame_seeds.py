#!/usr/bin/env python3
"""Seed frames (format version 2) for the frame_decode and drone_receive fuzz targets,
built without qipp by core/tests/vectors/make_wire_vectors.py's encoder.

    python3 fuzz/make_frame_seeds.py   # writes fuzz/corpus/{frame_decode,drone_receive}/seed-*
"""
import pathlib
import sys

here = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(here.parent / "core" / "tests" / "vectors"))
from make_wire_vectors import KEY, PAPER_CODES, frame  # noqa: E402

seeds = {
    "seed-paper-unsigned": frame(2, 1, 7, 3, 4, 1, 5, 5, PAPER_CODES),
    "seed-paper-signed": frame(2, 1, 7, 3, 4, 1, 5, 5, PAPER_CODES, KEY),
    "seed-one-pixel-unsigned": frame(1, 0, 0, 0, 0, 0, 1, 1, [0x4000]),
    "seed-one-pixel-signed": frame(1, 0, 0, 0, 0, 0, 1, 1, [0x4000], KEY),
    "seed-max-unsigned": frame(15, 65535, 2**32 - 1, 65535, 63, 63, 8, 8, [0xFFFF] * 64),
    "seed-max-signed": frame(15, 65535, 2**32 - 1, 65535, 63, 63, 8, 8, [0xFFFF] * 64, KEY),
    # Teammate 1 of drone_receive's drone, before and after a reboot.
    "seed-teammate-boot0": frame(1, 0, 5, 2, 10, 12, 5, 5, [0x6000] * 25, KEY),
    "seed-teammate-boot1": frame(1, 1, 0, 3, 11, 12, 5, 5, [0x6100] * 25, KEY),
}
for target in ["frame_decode", "drone_receive"]:
    d = here / "corpus" / target
    d.mkdir(parents=True, exist_ok=True)
    for name, data in seeds.items():
        (d / name).write_bytes(data)
print(f"wrote {len(seeds)} seeds into each of frame_decode, drone_receive")
