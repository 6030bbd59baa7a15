#!/usr/bin/env python3
"""The golden observation frames of docs/wire-format.md (version 2), computed without
qipp: the layout by hand, HMAC-SHA256 from Python's hmac, CRC-32C bitwise.

Run: python3 core/tests/vectors/make_wire_vectors.py > core/tests/vectors/wire_v2.txt
core/tests/wire.rs (golden_paper_frames) compares the Rust encoder with that file;
fuzz/make_frame_seeds.py builds the fuzzers' seed frames with `frame` below.
"""
import hashlib
import hmac
import struct


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


assert crc32c(b"123456789") == 0xE3069283  # the CRC-32C check value

KEY = bytes([0x5A] * 32)


def varint(n: int) -> bytes:
    out = b""
    while n >= 0x80:
        out += bytes([(n & 0x7F) | 0x80])
        n >>= 7
    return out + bytes([n])


def frame(sender, boot, seq, step, col, row, cam_x, cam_y, codes, key=None) -> bytes:
    """A version-2 frame: the body, the 6-byte HMAC-SHA256 tag if `key`, the CRC-32C."""
    assert len(codes) == cam_x * cam_y
    pixels = b"".join(struct.pack("<H", c) for c in codes)
    body = (
        bytes([2, 1 if key else 0, sender])
        + struct.pack("<H", boot)
        + struct.pack("<I", seq)
        + struct.pack("<H", step)
        + bytes([col, row, cam_x, cam_y])
        + varint(len(pixels))
        + pixels
    )
    if key:
        body += hmac.new(key, body, hashlib.sha256).digest()[:6]
    return body + struct.pack("<I", crc32c(body))


# Drone 2, boot epoch 1, seq 7, step 3, cell (4, 1), 5 x 5 camera, codes 0, 1000, ...,
# 23000 and a no-data (0xFFFF) last pixel.
PAPER_CODES = [k * 1000 for k in range(24)] + [0xFFFF]

if __name__ == "__main__":
    unsigned = frame(2, 1, 7, 3, 4, 1, 5, 5, PAPER_CODES)
    signed = frame(2, 1, 7, 3, 4, 1, 5, 5, PAPER_CODES, KEY)
    print("unsigned", len(unsigned), unsigned.hex())
    print("signed", len(signed), signed.hex())
