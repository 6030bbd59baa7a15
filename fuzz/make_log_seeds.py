#!/usr/bin/env python3
"""Seeds for the log_recover fuzz target: observation-log images written from the
format in core/src/observation_log.rs (independently of the Rust code), so the fuzzer
starts from whole logs, a torn record and a log that goes on in the next sector.

    python3 fuzz/make_log_seeds.py   # writes fuzz/corpus/log_recover/seed-*
"""
import os
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "core" / "tests" / "vectors"))
from make_wire_vectors import crc32c  # noqa: E402  (bitwise, checked against "123456789")

SECTOR, ALIGN, SIZE = 512, 4, 2048


def record(seq: int, kind: int, payload: bytes) -> bytes:
    body = bytes([0x51, kind]) + len(payload).to_bytes(2, "little") + seq.to_bytes(4, "little") + payload
    body += crc32c(body).to_bytes(4, "little")
    return body + b"\xff" * (-len(body) % ALIGN)


def image(records, torn_after=None):
    flash = bytearray(b"\xff" * SIZE)
    off = 0
    for seq, (kind, payload) in enumerate(records):
        r = record(seq, kind, payload)
        if off % SECTOR + len(r) > SECTOR:
            off = (off // SECTOR + 1) * SECTOR
        if torn_after is not None and seq == torn_after:
            r = r[: len(r) // 2]
        flash[off : off + len(r)] = r
        off += len(r)
    return bytes(flash)


here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus", "log_recover")
os.makedirs(here, exist_ok=True)
frames = [(1, bytes(range(k, k + 100))) for k in range(6)]
seeds = {
    "seed-empty": b"\xff" * SIZE,
    "seed-three": image([(1, b"\x01" * 25), (2, b""), (1, bytes(range(127)))]),
    "seed-two-sectors": image(frames),
    "seed-torn": image(frames, torn_after=4),
}
for name, data in seeds.items():
    with open(os.path.join(here, name), "wb") as f:
        f.write(data)
print("wrote", ", ".join(sorted(seeds)), "to", here)
