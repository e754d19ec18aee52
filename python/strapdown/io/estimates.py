"""Writing filter estimates: one CSV row per input sample."""
from __future__ import annotations

import csv

import numpy as np

from .atomic import atomic_write


class EstimatesWriter:
    """The estimates CSV written in chunks (a streamed log): the header with the
    first chunk, then the rows of each, in order, to an open text file."""

    def __init__(self, fh):
        self.fh, self.started = fh, False

    def write(self, t, results: dict) -> None:
        """t, then per filter F: F_q_w..F_q_z, F_roll, F_pitch, F_yaw (deg); a row per input."""
        blocks = [np.asarray(t, float)[:, None]]
        cols = ["t"]
        for name, r in results.items():
            cols += [f"{name}_q_{c}" for c in "wxyz"] + [f"{name}_{a}" for a in ("roll", "pitch", "yaw")]
            blocks += [r.q, r.euler_deg]
        if not self.started:
            csv.writer(self.fh).writerow(cols)
            self.started = True
        np.savetxt(self.fh, np.hstack(blocks), delimiter=",", fmt="%.9g")


def write_estimates(path, t, results: dict) -> None:
    """The whole estimates CSV at once (appears whole or not at all)."""
    with atomic_write(path, newline="") as fh:
        EstimatesWriter(fh).write(t, results)
