#!/usr/bin/env python3
"""Writes small PCD seeds for pcd_fuzzer (python3 make_pcd_seeds.py OUT_DIR): ascii, binary and
binary_compressed (LZF of literal runs only, the simplest valid stream), with x y z and
x y z intensity rgb label fields, following PCL's PCD v0.7 layout."""
import struct
import sys

POINTS = [(500000.0 + i, 5800000.0 + 2 * i, 100.0 + i) for i in range(3)]


def header(fields, sizes, types, n, data):
    return ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS %s\nSIZE %s\n"
            "TYPE %s\nCOUNT %s\nWIDTH %d\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\n"
            "DATA %s\n" % (" ".join(fields), " ".join(map(str, sizes)), " ".join(types),
                           " ".join("1" * len(fields)), n, n, data)).encode()


def lzf_literals(raw):
    out = b""
    for at in range(0, len(raw), 32):
        run = raw[at:at + 32]
        out += bytes([len(run) - 1]) + run
    return out


def rich(i):
    return POINTS[i] + (10.0 * i, 0x00FF8040 + i, 2 + i)


out = sys.argv[1]
xyz = (["x", "y", "z"], [8, 8, 8], ["F", "F", "F"], "<ddd")
full = (["x", "y", "z", "intensity", "rgb", "label"], [8, 8, 8, 4, 4, 4],
        ["F", "F", "F", "F", "U", "U"], "<dddfII")
for name, (fields, sizes, types, fmt) in {"xyz": xyz, "full": full}.items():
    rows = [POINTS[i] if len(fields) == 3 else rich(i) for i in range(3)]
    with open("%s/%s_ascii.pcd" % (out, name), "wb") as f:
        f.write(header(fields, sizes, types, 3, "ascii"))
        f.write(b"".join((" ".join(repr(v) for v in r) + "\n").encode() for r in rows))
    with open("%s/%s_binary.pcd" % (out, name), "wb") as f:
        f.write(header(fields, sizes, types, 3, "binary"))
        f.write(b"".join(struct.pack(fmt, *r) for r in rows))
    # binary_compressed stores each field's values together (structure of arrays).
    soa = b"".join(struct.pack("<" + fmt[1 + k], r[k]) for k in range(len(fields)) for r in rows)
    packed = lzf_literals(soa)
    with open("%s/%s_compressed.pcd" % (out, name), "wb") as f:
        f.write(header(fields, sizes, types, 3, "binary_compressed"))
        f.write(struct.pack("<II", len(packed), len(soa)) + packed)
