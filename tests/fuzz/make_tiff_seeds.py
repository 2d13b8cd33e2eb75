#!/usr/bin/env python3
"""Writes small GeoTIFF seeds for geotiff_fuzzer (python3 make_tiff_seeds.py OUT_DIR): float32 and
int16 DSMs, striped and tiled, raw and deflate, with and without GeoKeys and a nodata value.
Built byte by byte from the TIFF 6.0 and GeoTIFF 1.1 tag layouts, so no GDAL is needed."""
import struct
import sys
import zlib

TYPES = {"SHORT": (3, "H"), "LONG": (4, "I"), "DOUBLE": (12, "d"), "ASCII": (2, "s")}


def tiff(w, h, fmt, compress, tiled, geokeys, nodata):
    sample = {"f": (32, 3), "h": (16, 2)}[fmt]
    pixels = [(100.0 + 0.5 * r + 0.25 * c) if fmt == "f" else (100 + r + c)
              for r in range(h) for c in range(w)]
    if nodata is not None:
        pixels[0] = nodata
    raw = struct.pack("<%d%s" % (len(pixels), fmt), *pixels)
    blocks = [zlib.compress(raw) if compress else raw]  # one strip or one tile
    data = b"".join(blocks)
    tags = [(256, "SHORT", [w]), (257, "SHORT", [h]), (258, "SHORT", [sample[0]]),
            (259, "SHORT", [8 if compress else 1]), (262, "SHORT", [1]),
            (277, "SHORT", [1]), (284, "SHORT", [1]), (339, "SHORT", [sample[1]]),
            (33550, "DOUBLE", [0.5, 0.5, 0.0]),
            (33922, "DOUBLE", [0, 0, 0, 500000.0, 5800000.0, 0])]
    if tiled:
        tags += [(322, "SHORT", [w]), (323, "SHORT", [h]), (324, "LONG", [0]),
                 (325, "LONG", [len(data)])]
    else:
        tags += [(273, "LONG", [0]), (278, "SHORT", [h]), (279, "LONG", [len(data)])]
    if geokeys:  # projected, UTM 33N (EPSG 32633), metres
        tags.append((34735, "SHORT", [1, 1, 0, 3, 1024, 0, 1, 1, 3072, 0, 1, 32633,
                                      3076, 0, 1, 9001]))
    if nodata is not None:
        tags.append((42113, "ASCII", (str(nodata) + "\0").encode()))
    tags.sort()
    ifd_size = 2 + 12 * len(tags) + 4
    extra_at = 8 + ifd_size
    extra = b""
    entries = b""
    offset_fix = []
    for tag, kind, values in tags:
        code, f = TYPES[kind]
        if kind == "ASCII":
            payload, count = values, len(values)
        else:
            payload, count = struct.pack("<%d%s" % (len(values), f), *values), len(values)
        if len(payload) <= 4:
            entries += struct.pack("<HHI", tag, code, count) + payload.ljust(4, b"\0")
        else:
            entries += struct.pack("<HHII", tag, code, count, extra_at + len(extra))
            extra += payload + (b"\0" if len(payload) % 2 else b"")
        if tag in (273, 324):
            offset_fix.append(len(entries) - 4)
    data_at = extra_at + len(extra)
    entries = bytearray(entries)
    for at in offset_fix:
        entries[at:at + 4] = struct.pack("<I", data_at)
    return (b"II*\0" + struct.pack("<I", 8) + struct.pack("<H", len(tags)) + bytes(entries) +
            b"\0\0\0\0" + extra + data)


out = sys.argv[1]
for name, args in {
        "float_strip": (4, 3, "f", False, False, True, None),
        "float_deflate_nodata": (5, 4, "f", True, False, True, -9999.0),
        "int16_tiled": (16, 16, "h", False, True, True, None),
        "int16_nogeokeys_nodata": (3, 3, "h", True, False, False, -32768),
}.items():
    with open("%s/%s.tif" % (out, name), "wb") as f:
        f.write(tiff(*args))
