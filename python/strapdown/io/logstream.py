"""A log read in chunks of checked rows, for the commands that stream (estimate).

CSV logs are read chunk by chunk (io/csvfile.py's CsvStream, the rows the
whole-file reader reads) and checked as they come (io/_checks.py's Checks, the
messages of the whole-file checks); other formats (.mat, bags) are loaded whole
and handed out in slices.

    log = open_log("big.csv")
    for t, gyr, acc, mag, q_ref in log.chunks():
        if log.failed: continue        # a time error: counted to the end, then raised
        ...
    log.close()                        # raises the pending error; log.summary() then
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..recording import Recording, nominal_rate
from ._checks import Checks, summary, summary_line, time_hints

FIRST_BLOCK_S = 1.0  # the first chunk handed out covers at least this (reference field, hints)


class LogStream:
    def __init__(self, path, chunk: int | None = None, **kw):
        from . import detect_format, load
        from .csvfile import CsvStream, chunk_rows

        path = Path(path)
        self._path, self._kw = path, kw
        self.chunk = chunk or chunk_rows()
        self._csv = self._rec = None
        if detect_format(path) == "csv":
            self._csv = CsvStream(path, chunk=self.chunk, **kw)
            self.meta, self.frame, self.src = self._csv.meta, self._csv.frame, self._csv.src
            self.meta.setdefault("source", self.src)
            self.has_q = self._csv.has_q
            self.checks = Checks(self.src, mag_optional=not kw.get("require_mag", True))
        else:
            self._rec = load(path, **kw)
            self.meta, self.frame = self._rec.meta, self._rec.frame
            self.src = self.meta.get("source", path.name)
            self.has_q = self._rec.q_ref is not None
            self.checks = None
        self.rows = 0

    @property
    def total(self) -> int | None:
        """Rows in the log: exact for a loaded one, estimated from the file size for a CSV."""
        if self._rec is not None:
            return len(self._rec)
        return self._csv.estimated_rows()

    @property
    def failed(self) -> bool:
        return self.checks is not None and self.checks.failed

    def chunks(self):
        """(t, gyr, acc, mag, q_ref or None) per chunk; the first covers the first
        FIRST_BLOCK_S seconds at least (or the whole log)."""
        if self._rec is not None:
            r = self._rec
            for i in range(0, len(r), self.chunk):
                sl = slice(i, i + self.chunk)
                self.rows += len(r.t[sl])
                yield r.t[sl], r.gyr[sl], r.acc[sl], r.mag[sl], None if r.q_ref is None else r.q_ref[sl]
            return
        buf = []
        for part in self._csv.chunks():
            t, gyr, acc, mag = self.checks.add(*part[:4], lines=part[5])
            part = (t, gyr, acc, mag, part[4])
            self.rows += len(t)
            if buf is not None:
                buf.append(part)
                if not self.failed and not (t[-1] - buf[0][0][0] > FIRST_BLOCK_S):
                    continue  # (a time error: handed out at once, raised at close)
                part, buf = self._first(buf), None
            yield part
        if buf:
            yield self._first(buf)

    def _first(self, parts):
        # the first block, whole: the unit hints of the whole-file reader, on it
        cat = lambda i: np.concatenate([p[i] for p in parts])  # noqa: E731
        t, gyr, acc, mag = cat(0), cat(1), cat(2), cat(3)
        q = cat(4) if parts[0][4] is not None else None
        if not self.failed:
            self._csv.plausibility(gyr, acc, mag)
            med = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
            self.meta["warnings"].extend(time_hints(t, gyr, acc, mag, med, self.meta))
        return t, gyr, acc, mag, q

    def any_mag(self) -> bool:
        """Has the log one finite magnetometer row? (For a CSV whose first block has
        none: read on until one, from a second reader.)"""
        if self._rec is not None:
            return bool(np.isfinite(self._rec.mag).all(axis=1).any())
        if "mag_x" not in self.meta["columns"]:
            return False
        from .csvfile import CsvStream
        for part in CsvStream(self._path, chunk=self.chunk, **self._kw).chunks():
            if np.isfinite(part[3]).all(axis=1).any():
                return True
        return False

    def close(self) -> None:
        """Raises what the checks found (InputError); else completes meta."""
        if self.checks is not None:
            self.checks.raise_errors()
            self.meta.update(self.checks.meta())

    def rate(self) -> float:
        if self._rec is not None:
            return self._rec.rate
        c = self.checks
        return nominal_rate(c.n, c.median_step(), c.t_last - c.t_first, self.meta)

    def summary(self) -> str:
        """io.summary's line, for the whole log (after close)."""
        if self._rec is not None:
            return summary(self._rec)
        c = self.checks
        return summary_line(self.meta, c.n, c.t_last - c.t_first, self.rate(), self.has_q, self.frame)

    def block_recording(self, t, gyr, acc, mag, q) -> Recording:
        """A Recording of one block sharing the log's meta (for code that takes one)."""
        return Recording(t, gyr, acc, mag, q, None, self.frame, self.meta)


def open_log(path, **kw) -> LogStream:
    """The log at `path` in chunks; keywords as io.load's (and chunk: rows per chunk)."""
    from . import check_load_args
    check_load_args(Path(path), {k: v for k, v in kw.items() if k != "chunk"})
    return LogStream(path, **kw)
