"""What a source publishes and the server sends on: attitude samples and the live status.

A source (its own thread) calls `push` per sample and `update` for the status; the
server's event loop calls `take` every batch period and sends what came since. Every
sample gets a running index, so the page can count what it did not receive.
"""
from __future__ import annotations

import collections
import math
import threading
import time

import numpy as np

from ..quat import euler_deg

HISTORY_S = 30.0          # what a page that connects late is sent (the strip charts' span)
RATE_WINDOW_S = 2.0       # sample rate measured over the last 2 s of board time
# SD_FLAG_* bits (src/sd_status.h)
FLAG_REJECTED, FLAG_NO_MAG, FLAG_REST, FLAG_MAG_DIST = 0x10, 0x20, 0x40, 0x80


def _num(v: float, nd: int):
    return None if not math.isfinite(v) else round(v, nd)


class Hub:
    def __init__(self, frame: str = "ned"):
        self.frame = frame
        self._lock = threading.Lock()
        self._pending: list[tuple] = []
        self._history: collections.deque = collections.deque()
        self._times: collections.deque = collections.deque()
        self.status: dict = {"state": "starting", "error": None, "frame": frame}
        self._ver = 0
        self._sent_ver = -1
        self.count = 0
        self.counts = {"rest": 0, "mag_rejected": 0, "rejected": 0}
        self.config_handler = None          # source hook: dict -> message (board sources)

    def push(self, t: float, q, flags: int = 0, sent: float | None = None, sensors=None) -> None:
        """One sample: board time t (s), q [w, x, y, z] body -> navigation (NaN: no estimate
        yet), SD_FLAG_* bits, the wall time (epoch s) it left the board and, for a board in
        raw mode, its sensors [gyr rad/s, acc m/s^2, mag uT] (9 values, SI as the decoder
        converts them) for the page's own filter."""
        sent = time.time() if sent is None else sent
        with self._lock:
            self.count += 1
            self._pending.append((self.count, float(t), *(float(v) for v in q), int(flags), sent,
                                  None if sensors is None else [float(v) for v in sensors]))
            self._times.append(float(t))
            while self._times and self._times[-1] - self._times[0] > RATE_WINDOW_S:
                self._times.popleft()
            for key, bits in (("rest", FLAG_REST), ("mag_rejected", FLAG_NO_MAG | FLAG_MAG_DIST),
                              ("rejected", FLAG_REJECTED)):
                if flags & bits:
                    self.counts[key] += 1

    def update(self, **kw) -> None:
        with self._lock:
            self.status.update(kw)
            self._ver += 1

    def reset_rate(self) -> None:
        """A new stream (board reset, new run): the rate window starts again."""
        with self._lock:
            self._times.clear()

    def sample_rate(self) -> float | None:
        with self._lock:
            ts = list(self._times)
        if len(ts) < 2 or ts[-1] <= ts[0]:
            return None
        return (len(ts) - 1) / (ts[-1] - ts[0])

    def take(self) -> tuple[list, dict | None]:
        """(rows, status or None when unchanged): rows are
        [index, t, w, x, y, z, roll, pitch, yaw (deg, ZYX), flags, sent_ms], and for a raw
        sample a 12th item, its 9 sensor values at full precision (NaN: null)."""
        with self._lock:
            pend, self._pending = self._pending, []
            changed = self._ver != self._sent_ver
            self._sent_ver = self._ver
            status = dict(self.status, counts=dict(self.counts), samples=self.count) if changed else None
        rows = self._rows(pend)
        if rows:
            self._history.extend(rows)
            while self._history and self._history[-1][1] - self._history[0][1] > HISTORY_S:
                self._history.popleft()
            if status is None:  # counters move with every batch
                status = {"samples": self.count, "counts": dict(self.counts)}
            status["sample_rate"] = _num(self.sample_rate() or math.nan, 2)
        return rows, status

    def history(self) -> list:
        return list(self._history)

    @staticmethod
    def _rows(pend: list) -> list:
        if not pend:
            return []
        a = np.array([p[2:6] for p in pend], np.float64)
        # the C core's ZYX angles (the same as `strapdown estimate` reports)
        eul = euler_deg(a)
        out = []
        for p, e in zip(pend, eul):
            row = [p[0], _num(p[1], 6), *(_num(v, 7) for v in p[2:6]),
                   *(_num(float(v), 4) for v in e), p[6], round(p[7] * 1000.0, 2)]
            if p[8] is not None:  # unrounded: the page's float32 filter sees what the host's does
                row.append([v if math.isfinite(v) else None for v in p[8]])
            out.append(row)
        return out
