"""The compact, lossless-enough storage of raw MR.CLAM tables inside the package.

Each table of :func:`slamedu.datasets.mrclam.read_raw` is stored as integers at a fixed
resolution (``SCALES``): times, speeds, turn rates, ranges and bearings to 1e-3 (the
resolution they are published with), Vicon headings to 1e-4 (also as published) and Vicon
positions to 1e-5 m. Times and Vicon positions are delta-encoded (successive differences are
small integers that compress well). ``encode`` and ``decode`` are inverse up to that rounding.
"""
from __future__ import annotations

import numpy as np

#: table -> resolution of each column
SCALES = {
    "odometry": (1e-3, 1e-3, 1e-3),
    "measurements": (1e-3, 1.0, 1e-3, 1e-3),
    "groundtruth": (1e-3, 1e-5, 1e-5, 1e-4),
}
#: columns stored as successive differences (after the first value)
DELTA = {"odometry": (0,), "measurements": (0,), "groundtruth": (0, 1, 2)}


def encode(raw: dict, prefix: str = "") -> dict:
    """Integer arrays for ``np.savez_compressed``; ``decode`` inverts them."""
    out = {}
    for table, scales in SCALES.items():
        values = np.asarray(raw[table], dtype=float)
        for col, scale in enumerate(scales):
            ints = np.rint(values[:, col] / scale).astype(np.int64)
            if col in DELTA[table]:
                out[f"{prefix}{table}_{col}_first"] = ints[:1]
                ints = np.diff(ints)
            out[f"{prefix}{table}_{col}"] = ints.astype(np.int32 if np.abs(ints).max(initial=0) > 32000 else np.int16)
    out[f"{prefix}landmarks"] = np.asarray(raw["landmarks"], dtype=float)
    out[f"{prefix}barcodes"] = np.asarray(raw["barcodes"], dtype=np.int16)
    return out


def decode(archive, prefix: str = "") -> dict:
    """The raw tables (float arrays, as ``read_raw`` returns them) from ``encode``'s arrays."""
    raw = {}
    for table, scales in SCALES.items():
        columns = []
        for col, scale in enumerate(scales):
            ints = np.asarray(archive[f"{prefix}{table}_{col}"], dtype=np.int64)
            if col in DELTA[table]:
                ints = np.concatenate([archive[f"{prefix}{table}_{col}_first"].astype(np.int64), ints]).cumsum()
            columns.append(ints * scale)
        raw[table] = np.column_stack(columns)
    raw["landmarks"] = np.asarray(archive[f"{prefix}landmarks"], dtype=float)
    raw["barcodes"] = np.asarray(archive[f"{prefix}barcodes"], dtype=float)
    return raw
