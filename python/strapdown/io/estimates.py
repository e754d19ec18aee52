"""Writing filter estimates: one CSV row per input sample."""
from __future__ import annotations

import csv

import numpy as np

from .atomic import atomic_write


def write_estimates(path, t, results: dict) -> None:
    """t, then per filter F: F_q_w..F_q_z, F_roll, F_pitch, F_yaw (deg); one row per input."""
    cols = ["t"]
    blocks = [np.asarray(t, float)[:, None]]
    for name, r in results.items():
        cols += [f"{name}_q_{c}" for c in "wxyz"] + [f"{name}_{a}" for a in ("roll", "pitch", "yaw")]
        blocks += [r.q, r.euler_deg]
    with atomic_write(path, newline="") as fh:
        csv.writer(fh).writerow(cols)
        np.savetxt(fh, np.hstack(blocks), delimiter=",", fmt="%.9g")
