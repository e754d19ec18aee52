"""The in-memory form of an IMU log, shared by every stage of the pipeline.

Units are SI and fixed (docs/conventions.md): t in s, gyr in rad/s, acc in
m/s^2 (specific force), mag in uT, q_ref [w, x, y, z] body -> navigation.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SENSOR_COLUMNS = ["t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z", "mag_x", "mag_y", "mag_z"]
TRUTH_COLUMNS = ["q_w", "q_x", "q_y", "q_z"]


def nominal_rate(n: int, median_dt: float, span: float, meta: dict) -> float:
    """1 / the median step; mostly duplicate timestamps: the mean step over the span."""
    if n < 2:
        return float(meta.get("rate", 0.0))
    if not median_dt > 0:
        return (n - 1) / span if span > 0 else float(meta.get("rate", 0.0))
    return 1.0 / median_dt


@dataclass
class Recording:
    t: np.ndarray                       # (N,) seconds, non-decreasing
    gyr: np.ndarray                     # (N, 3) rad/s, body frame
    acc: np.ndarray                     # (N, 3) m/s^2 specific force, body frame
    mag: np.ndarray                     # (N, 3) uT, body frame
    q_ref: np.ndarray | None = None     # (N, 4) truth, body -> navigation, may hold NaN
    movement: np.ndarray | None = None  # (N,) bool: samples the BROAD metrics count
    frame: str = "ned"                  # navigation frame of q_ref ("ned" or "enu")
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def rate(self) -> float:
        """Nominal sample rate from the median time step."""
        if len(self.t) < 2:
            return float(self.meta.get("rate", 0.0))
        return nominal_rate(len(self.t), float(np.median(np.diff(self.t))),
                            float(self.t[-1] - self.t[0]), self.meta)

    def slice(self, sl: slice) -> "Recording":
        cut = lambda a: None if a is None else a[sl]  # noqa: E731
        return Recording(self.t[sl], self.gyr[sl], self.acc[sl], self.mag[sl], cut(self.q_ref),
                         cut(self.movement), self.frame, dict(self.meta))


def write_csv(rec: Recording, path: str | Path, extra: dict[str, np.ndarray] | None = None,
              header: bool = True) -> None:
    """Writes the canonical CSV layout (SENSOR_COLUMNS, then truth if any, then extra),
    whole or not at all. `header`: first the `# key: value` lines of io/header.py (frame,
    reference field, units, rate, axes) that the readers use."""
    from .io.atomic import atomic_write
    from .io.header import header_lines

    cols = list(SENSOR_COLUMNS)
    blocks = [rec.t[:, None], rec.gyr, rec.acc, rec.mag]
    if rec.q_ref is not None:
        cols += TRUTH_COLUMNS
        blocks.append(rec.q_ref)
    for name, arr in (extra or {}).items():
        arr = np.asarray(arr, float)
        arr = arr[:, None] if arr.ndim == 1 else arr
        cols += [name] if arr.shape[1] == 1 else [f"{name}_{i}" for i in range(arr.shape[1])]
        blocks.append(arr)
    table = np.hstack(blocks)
    m = rec.meta
    with atomic_write(path, newline="") as fh:
        if header:
            fh.write(header_lines(frame=rec.frame, mag_ref_ned=m.get("mag_ref_ned"),
                                  field=m.get("field"), rate=m.get("rate")))
        w = csv.writer(fh)
        w.writerow(cols)
        np.savetxt(fh, table, delimiter=",", fmt="%.10g")
