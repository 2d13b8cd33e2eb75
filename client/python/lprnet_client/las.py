"""Reads uncompressed LAS 1.0-1.4 (point formats 0-10) into float64 numpy arrays.

Written here because no Debian Python package reads LAS; it reads what the wire needs
(coordinates, intensity, classification, number of returns, RGB and the CRS), nothing more.
"""
import struct
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

# Byte offset of RGB in each point format's record (None: no RGB).
_RGB_OFFSET = {0: None, 1: None, 2: 20, 3: 28, 4: None, 5: 28, 6: None, 7: 30, 8: 30, 9: None,
               10: 30}
_MIN_LENGTH = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
# GeoTIFF linear unit codes the LAS CRS may name (metres per unit).
_UNITS = {9001: 1.0, 9002: 0.3048, 9003: 1200.0 / 3937.0}


@dataclass
class Cloud:
    """A point cloud as the service receives it: georeferenced float64 coordinates."""
    xyz: np.ndarray                                  # (n, 3) float64
    intensity: Optional[np.ndarray] = None           # (n,) uint16
    classification: Optional[np.ndarray] = None      # (n,) uint8
    number_of_returns: Optional[np.ndarray] = None   # (n,) uint8
    rgb: Optional[np.ndarray] = None                 # (n, 3) uint16
    crs: str = ""                                    # "EPSG:n", OGC WKT, or "" when unknown
    vertical_crs: str = ""
    linear_unit_m: float = 0.0                       # 0: as the CRS says (metres by default)
    name: str = field(default="")

    def __len__(self):
        return len(self.xyz)


def _crs_from_vlrs(vlrs):
    wkt, epsg, vertical, unit = "", 0, 0, 0.0
    for user_id, record_id, data in vlrs:
        if user_id != "LASF_Projection":
            continue
        if record_id == 2112 and not wkt:
            text = data.split(b"\0", 1)[0].decode("utf-8", "replace")
            wkt = text if "[" in text else ""   # some writers store an empty string
        elif record_id == 34735 and len(data) >= 8:
            keys = np.frombuffer(data[:len(data) // 2 * 2], dtype="<u2")
            n = int(keys[3])
            projected = geographic = 0
            for k in range(min(n, (len(keys) - 4) // 4)):
                key_id, location, _, value = (int(v) for v in keys[4 + 4 * k:8 + 4 * k])
                if location != 0:
                    continue  # the keys needed are stored inline
                if key_id == 3072:
                    projected = value
                elif key_id == 2048:
                    geographic = value
                elif key_id == 4096:
                    vertical = value
                elif key_id == 3076:
                    unit = _UNITS.get(value, 0.0)
            valid = [c for c in (projected, geographic) if 0 < c != 32767]
            epsg = valid[0] if valid else 0
    crs = wkt or (f"EPSG:{epsg}" if epsg else "")
    vertical_crs = f"EPSG:{vertical}" if 0 < vertical != 32767 else ""
    return crs, vertical_crs, unit


def read_las(path) -> Cloud:
    """Reads an uncompressed LAS file; raises ValueError with the reason when it cannot."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 227 or data[:4] != b"LASF":
        raise ValueError(f"{path}: not a LAS file (no LASF signature)")
    minor = data[25]
    header_size, point_offset, n_vlrs = struct.unpack_from("<HII", data, 94)
    pf, record_length, legacy_count = struct.unpack_from("<BHI", data, 104)
    if pf & 0xC0:
        raise ValueError(f"{path}: LAZ (compressed) points; decompress it first, e.g. "
                         "`lprnet convert in.laz out.las`")
    if pf not in _MIN_LENGTH:
        raise ValueError(f"{path}: point data format {pf} is not LAS 1.0-1.4")
    if record_length < _MIN_LENGTH[pf]:
        raise ValueError(f"{path}: record length {record_length} < {_MIN_LENGTH[pf]} for "
                         f"format {pf}")
    scale = np.array(struct.unpack_from("<3d", data, 131))
    offset = np.array(struct.unpack_from("<3d", data, 155))
    count = legacy_count
    if minor >= 4 and header_size >= 255:
        count = struct.unpack_from("<Q", data, 247)[0] or legacy_count
    if point_offset + count * record_length > len(data):
        raise ValueError(f"{path}: {count} points of {record_length} bytes do not fit in "
                         f"{len(data)} bytes (truncated?)")

    vlrs, at = [], header_size
    for _ in range(n_vlrs):
        if at + 54 > point_offset:
            raise ValueError(f"{path}: variable-length records overrun the point data")
        user_id = data[at + 2:at + 18].split(b"\0", 1)[0].decode("ascii", "replace")
        record_id, length = struct.unpack_from("<HH", data, at + 18)
        vlrs.append((user_id, record_id, data[at + 54:at + 54 + length]))
        at += 54 + length

    records = np.frombuffer(data, dtype=np.uint8, count=count * record_length,
                            offset=point_offset).reshape(count, record_length)
    ints = records[:, 0:12].copy().view("<i4").reshape(count, 3)
    xyz = ints.astype(np.float64) * scale + offset
    intensity = records[:, 12:14].copy().view("<u2").reshape(count)
    if pf >= 6:
        number_of_returns = (records[:, 14] >> 4).copy()
        classification = records[:, 16].copy()
    else:
        number_of_returns = ((records[:, 14] >> 3) & 0x07).copy()
        classification = (records[:, 15] & 0x1F).copy()
    rgb = None
    if _RGB_OFFSET[pf] is not None:
        o = _RGB_OFFSET[pf]
        rgb = records[:, o:o + 6].copy().view("<u2").reshape(count, 3)
    crs, vertical_crs, unit = _crs_from_vlrs(vlrs)
    return Cloud(xyz=xyz, intensity=intensity, classification=classification,
                 number_of_returns=number_of_returns, rgb=rgb, crs=crs,
                 vertical_crs=vertical_crs, linear_unit_m=unit, name=str(path))
