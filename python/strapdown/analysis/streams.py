"""Chunked sample sources for the Allan analysis: memory stays bounded by
the chunk, whatever the record length.

    src = open_source("static.csv")                      # chunked CSV
    src = open_source("gyr.npy", rate=1000)              # memory-mapped
    src = open_source("-", fmt="f32le", channels=6, rate=1000)   # stdin
    for x in src.chunks(): ...                           # (n, C) float64
    src.timing.report()                                  # gaps / jitter

BROAD .mat/.hdf5 and recorder logs go through `strapdown.io.load` (they
fit in memory). Bad input raises InputError.
"""
from __future__ import annotations

import sys
import warnings as pywarnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..errors import Fix, InputError
from ..io._checks import acc_in_g_hint
from ..recording import SENSOR_COLUMNS

SENSORS = SENSOR_COLUMNS[1:]  # gyr_x .. mag_z
RAW_FORMATS = {"f32le": "<f4", "f64le": "<f8", "i16le": "<i2"}
FORMATS = ("auto", "csv", "npy", "mat") + tuple(RAW_FORMATS)
CHUNK_ROWS = 1 << 16
GAP_FACTOR = 1.5      # a step longer than this times the nominal step is a gap
JITTER_ERROR = 0.10   # RMS step deviation / step above which the data are rejected
JITTER_WARN = 0.01


def default_names(c: int) -> list[str]:
    if c == 9:
        return list(SENSORS)
    if c == 6:
        return list(SENSORS[:6])
    if c == 3:
        return list(SENSORS[:3])
    return [f"ch{i}" for i in range(c)]


@dataclass
class TimeCheck:
    """Streaming check of a time column: gaps, non-increasing steps, jitter. Rows are
    named by their file line (push(t, lines) from a CSV), else by 0-based sample."""
    nominal: float | None = None
    n: int = 0
    t0: float | None = None
    t_last: float | None = None
    sum_dev2: float = 0.0
    steps: int = 0
    gaps: int = 0
    backwards: int = 0
    worst: tuple = (0.0, 0.0, 0)   # (dt, t, row) of the longest step
    first_back: int | None = None  # row of the first non-increasing step
    word: str = "sample"
    pos_last: int | None = None

    def push(self, t: np.ndarray, lines=None) -> None:
        t = np.asarray(t, float).ravel()
        if t.size == 0:
            return
        if lines is None:
            pos = np.arange(self.n, self.n + t.size)
        else:
            pos, self.word = np.asarray(lines, np.int64), "line"
        if not np.all(np.isfinite(t)):
            i = int(np.flatnonzero(~np.isfinite(t))[0])
            raise InputError(f"time column: non-finite value at {self.word} {pos[i]}")
        full = t if self.t_last is None else np.concatenate([[self.t_last], t])
        fpos = pos if self.pos_last is None else np.concatenate([[self.pos_last], pos])
        dt = np.diff(full)
        if self.t0 is None:
            self.t0 = float(t[0])
        if self.nominal is None and dt.size:
            pos_dt = dt[dt > 0]
            self.nominal = float(np.median(pos_dt)) if pos_dt.size else None
        if dt.size and self.nominal:
            bad = dt > GAP_FACTOR * self.nominal
            self.gaps += int(bad.sum())
            back = np.flatnonzero(dt <= 0)
            if back.size and self.first_back is None:
                self.first_back = int(fpos[back[0] + 1])
            self.backwards += back.size
            k = int(np.argmax(dt))
            if dt[k] > self.worst[0]:
                self.worst = (float(dt[k]), float(full[k]), int(fpos[k]))
            ok = dt[~bad & (dt > 0)]
            self.sum_dev2 += float(((ok - self.nominal) ** 2).sum())
            self.steps += ok.size
        self.n += t.size
        self.t_last = float(t[-1])
        self.pos_last = int(pos[-1])

    @property
    def jitter(self) -> float:
        """RMS deviation of the regular steps, relative to the nominal step."""
        if not self.steps or not self.nominal:
            return 0.0
        return float(np.sqrt(self.sum_dev2 / self.steps) / self.nominal)

    @property
    def rate(self) -> float | None:
        if self.n < 2 or self.t_last is None or self.t_last <= self.t0:
            return None
        return (self.n - 1) / (self.t_last - self.t0)

    def check(self) -> str | None:
        """Raises InputError on gaps/reversals/strong jitter; returns a warning or None."""
        if self.backwards:
            raise InputError(f"time column: {self.backwards} non-increasing step(s), the first at "
                             f"{self.word} {self.first_back}: duplicated or reordered samples")
        if self.gaps:
            raise InputError(f"time column: {self.gaps} gap(s) longer than {GAP_FACTOR:g} x the "
                             f"{self.nominal:.6g} s step (largest {self.worst[0]:.6g} s after t = "
                             f"{self.worst[1]:.6g} s at {self.word} {self.worst[2]}); the Allan "
                             f"variance needs evenly spaced samples: analyse the pieces separately")
        j = self.jitter
        if j > JITTER_ERROR:
            raise InputError(f"time column: timing jitter {100 * j:.1f}% RMS of the step "
                             f"(limit {100 * JITTER_ERROR:g}%): resample onto a regular grid first")
        if j > JITTER_WARN:
            return f"timing jitter {100 * j:.1f}% RMS of the step: short-tau points are approximate"
        return None


@dataclass
class Source:
    name: str
    columns: list
    rate: float | None               # nominal rate known before reading (file or given)
    total: int | None                # samples, when known (progress bar)
    _chunks: Callable[[], Iterator[tuple]]  # (x, t or None, file lines or None) per chunk
    scale: np.ndarray | None = None  # per-channel factor applied to the deviations (raw counts)
    timing: TimeCheck = field(default_factory=TimeCheck)
    select_idx: list | None = None
    notes: list = field(default_factory=list)  # warnings known from the file itself
    si: bool = False  # columns named from the data's own labels, in SI units (not raw counts)
    late: list = field(default_factory=list)  # warnings found while reading (a truncated last row)

    def select(self, names) -> "Source":
        """Keep some columns: names, groups ('gyr', 'acc', 'mag') or indices."""
        if names is None:
            return self
        if isinstance(names, str):
            names = [s.strip() for s in names.split(",") if s.strip()]
        idx = []
        for nm in names:
            if nm in ("gyr", "acc", "mag"):
                got = [i for i, c in enumerate(self.columns) if c.startswith(nm + "_")]
                if not got:
                    raise InputError(f"columns: no {nm} columns in {self.name} "
                                     f"(have {', '.join(self.columns)})")
                idx += got
            elif nm in self.columns:
                idx.append(self.columns.index(nm))
            elif nm.isdigit() and int(nm) < len(self.columns):
                idx.append(int(nm))
            else:
                raise InputError(f"columns: unknown column {nm!r} in {self.name} "
                                 f"(have {', '.join(self.columns)})")
        base = self.select_idx if self.select_idx is not None else list(range(len(self.columns)))
        return Source(self.name, [self.columns[i] for i in idx], self.rate, self.total, self._chunks,
                      None if self.scale is None else self.scale[idx], self.timing,
                      [base[i] for i in idx], list(self.notes), self.si, self.late)

    def chunks(self) -> Iterator[np.ndarray]:
        for x, _ in self.numbered_chunks():
            yield x

    def numbered_chunks(self) -> Iterator[tuple]:
        """(x (n, C), the rows' file lines or None) per chunk; the time column checked."""
        for x, t, lines in self._chunks():
            if t is not None:
                self.timing.push(t, lines)
            if self.select_idx is not None:
                x = x[:, self.select_idx]
            yield x, lines


def _sensor_names(names: list[str], given) -> list[str]:
    if given is None:
        return default_names(len(names)) if all(n.startswith("ch") for n in names) else names
    given = [s.strip() for s in (given.split(",") if isinstance(given, str) else given)]
    if len(given) != len(names):
        raise InputError(f"names: {len(given)} names for {len(names)} channels")
    return given


def _open_csv(path: Path, rate: float | None, chunk_rows: int) -> Source:
    """A CSV through io's table reader: sensor columns by name (and unit, from the
    name or the '# units:' line), else every column but time; no header: by count."""
    from ..io import units
    from ..io.csvfile import canonical_name, split_header
    from ..io.csvtable import CsvTable

    tab = CsvTable(path, chunk_rows)
    hunits = tab.meta.get("units", {})
    cells = tab.names
    tcol, cols, names, factors = None, [], [], []
    if tab.has_header:
        for i, cell in enumerate(cells):
            canon = canonical_name(cell)
            _, unit = split_header(cell)
            if unit is None and canon is not None:  # the '# units:' line, if any
                unit = hunits.get("t" if canon == "t" else canon[:3])
            if canon == "t":
                tcol, tfac = i, units.factor("t", unit)
            elif canon in SENSORS:
                cols.append(i)
                names.append(canon)
                factors.append(units.factor(canon[:3], unit))
        if not cols:  # no sensor names: every numeric column but time
            cols = [i for i in range(len(cells)) if i != tcol]
            names = [cells[i] or f"ch{i}" for i in cols]
            factors = [1.0] * len(cols)
    else:
        cols = list(range(len(cells)))
        names = default_names(len(cols))
        factors = [1.0] * len(cols)
    usecols = ([tcol] if tcol is not None else []) + cols
    fac = np.asarray(factors, float)

    def gen():
        for a, lines in tab.chunks(usecols):
            if tcol is not None:
                yield a[:, 1:] * fac, a[:, 0] * tfac, lines
            else:
                yield a * fac, None, lines

    total = max(int(tab.size / tab.row_bytes), 1)  # estimate for the progress bar
    if rate is None and tcol is None:
        rate = tab.meta.get("rate")  # the '# rate:' line of a log without time stamps
    src = Source(path.name, names, rate, total, gen, si=tab.has_header, late=tab.warnings)
    _unit_hint(src, tab, cols, names, factors)
    if tcol is not None and rate is None:
        # nominal rate from the head of the file (the grid needs it up front)
        a = tab.head_rows([tcol], 2000)[0][:, 0]
        dt = np.diff(a * tfac)
        dt = dt[dt > 0]
        if dt.size:
            src.rate = float(1.0 / np.median(dt))
        else:
            raise InputError(f"{path.name}: the time column does not advance ({a.size} row(s) at the "
                             f"start of the file)", Fix("rate", "HZ"))
    return src


def _unit_hint(src: Source, tab, cols, names, factors) -> None:
    """The CSV reader's hint for an accelerometer in g read as m/s^2 (static log: norm ~1)."""
    acc = [i for i, nm in enumerate(names) if nm.startswith("acc_")]
    if len(acc) != 3 or any(factors[i] != 1.0 for i in acc):
        return
    a = tab.head_rows([cols[i] for i in acc], 200)[0]
    with np.errstate(all="ignore"), pywarnings.catch_warnings():
        pywarnings.simplefilter("ignore", RuntimeWarning)  # NaN rows: the engine names them
        n = float(np.nanmedian(np.linalg.norm(a, axis=1))) if a.size else float("nan")
    h = acc_in_g_hint(n)
    if h is not None:
        src.notes.append(h)


def _open_npy(path: Path, rate, names, chunk_rows: int) -> Source:
    try:
        a = np.load(path, mmap_mode="r", allow_pickle=False)
    except EOFError:
        raise InputError(f"{path.name}: empty .npy file")
    except (ValueError, OSError) as e:
        raise InputError(f"{path.name}: not a readable .npy file ({e})")
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    if a.ndim != 2 or a.dtype.kind not in "fiu":
        raise InputError(f"{path.name}: expected a numeric (N,) or (N, C) array, got {a.dtype} {a.shape}")
    names = _sensor_names([f"ch{i}" for i in range(a.shape[1])], names)

    def gen():
        for i in range(0, a.shape[0], chunk_rows):
            yield np.asarray(a[i:i + chunk_rows], dtype=np.float64), None, None

    return Source(path.name, names, rate, a.shape[0], gen)


def _open_raw(path: str, fmt: str, channels: int | None, rate, names, chunk_rows: int) -> Source:
    if not channels or channels < 1:
        raise InputError(f"format {fmt} needs the number of interleaved channels per row",
                         Fix("channels", "C"))
    dt = np.dtype(RAW_FORMATS[fmt])
    row = dt.itemsize * channels
    if path == "-":
        fh, total, name = sys.stdin.buffer, None, "stdin"
    else:
        p = Path(path)
        if not p.exists():
            raise InputError(f"{path}: no such file")
        size = p.stat().st_size
        if size % row:
            raise InputError(f"{p.name}: {size} bytes is not a whole number of {channels}-channel "
                             f"{fmt} rows ({row} bytes each)")
        fh, total, name = None, size // row, p.name
    names = _sensor_names([f"ch{i}" for i in range(channels)], names)
    scale = None

    def gen():
        f = fh if fh is not None else open(path, "rb")
        try:
            buf = bytearray(row * chunk_rows)
            view = memoryview(buf)
            carry = 0
            while True:
                got = carry
                while got < len(buf):
                    k = f.readinto(view[got:]) if hasattr(f, "readinto") else None
                    if k is None:
                        data = f.read(len(buf) - got)
                        k = len(data)
                        view[got:got + k] = data
                    if not k:
                        break
                    got += k
                whole = got // row * row
                if whole:
                    with np.errstate(invalid="ignore"):  # NaN in the file: the engine names it
                        a = np.frombuffer(view[:whole], dtype=dt).reshape(-1, channels).astype(np.float64)
                    yield a, None, None
                carry = got - whole
                if got < len(buf):
                    if carry:
                        raise InputError(f"{name}: trailing {carry} bytes are not a whole "
                                         f"{channels}-channel {fmt} row")
                    return
                view[:carry] = view[whole:got]
        finally:
            if fh is None:
                f.close()

    return Source(name, names, rate, total, gen, scale)


def _open_recording(path: Path, columns=None) -> Source:
    from .. import io as sio

    rec = sio.load(path)
    x = np.hstack([rec.gyr, rec.acc, rec.mag])
    names = list(SENSORS)
    if np.all(np.isnan(rec.mag)):
        x, names = x[:, :6], names[:6]
    t = np.asarray(rec.t, float)

    def gen():
        for i in range(0, len(t), CHUNK_ROWS):
            yield x[i:i + CHUNK_ROWS], t[i:i + CHUNK_ROWS], None

    rate = float(rec.meta.get("rate") or rec.rate)
    src = Source(path.name, names, rate, len(t), gen, si=True)
    if rec.movement is not None and np.any(rec.movement):
        src.notes.append(f"{100 * np.mean(rec.movement):.0f}% of the samples are marked as moving: "
                         f"the noise model assumes a static recording")
    return src


def open_source(path, fmt: str = "auto", channels: int | None = None, rate: float | None = None,
                names=None, scale=None, chunk_rows: int | None = None) -> Source:
    """Opens IN for streaming. fmt: auto (by extension), csv, npy, mat (BROAD
    and anything else strapdown.io.load reads), f32le, f64le, i16le (raw
    interleaved little-endian rows; path '-' is stdin). names: channel names
    for npy/raw. scale: factor(s) turning raw values into SI units (applied
    to the deviations, so integer counts are still summed exactly). chunk_rows:
    rows per chunk (a CSV: io's, STRAPDOWN_CSV_CHUNK or 8192, the engine's block;
    other inputs 65536)."""
    path = str(path)
    if path != "-" and Path(path).is_dir():
        raise InputError(f"{path}: is a directory, not a file")
    if fmt not in FORMATS:
        raise InputError(f"unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    if fmt == "auto":
        if path == "-":
            raise InputError("reading stdin needs a raw format and its channels",
                             Fix("format", "f32le|f64le|i16le (and channels C)"))
        ext = Path(path).suffix.lower()
        fmt = {".csv": "csv", ".txt": "csv", ".tsv": "csv", ".npy": "npy", ".mat": "mat",
               ".hdf5": "mat", ".h5": "mat", ".bag": "mat", ".db3": "mat", ".mcap": "mat",
               ".f32": "f32le", ".f64": "f64le", ".i16": "i16le"}.get(ext)
        if fmt is None:
            raise InputError(f"{Path(path).name}: unknown file type {ext or '(no extension)'!r}",
                             Fix("format", "|".join(FORMATS[1:])))
    if fmt in RAW_FORMATS:
        src = _open_raw(path, fmt, channels, rate, names, chunk_rows or CHUNK_ROWS)
    else:
        p = Path(path)
        if not p.exists():
            raise InputError(f"{path}: no such file")
        if fmt == "csv":
            from ..io.csvfile import chunk_rows as csv_chunk_rows
            src = _open_csv(p, rate, chunk_rows or csv_chunk_rows())
        elif fmt == "npy":
            src = _open_npy(p, rate, names, chunk_rows or CHUNK_ROWS)
        else:
            src = _open_recording(p)
        if rate is not None:
            src.rate = float(rate)
    if scale is not None:
        try:
            s = np.atleast_1d(np.asarray([float(v) for v in str(scale).split(",")]
                                         if isinstance(scale, str) else scale, float))
        except ValueError:
            raise InputError(f"scale: not a number or comma-separated numbers: {scale!r}") from None
        if s.size == 1:
            s = np.full(len(src.columns), s[0])
        if s.size != len(src.columns) or not np.all(np.isfinite(s)) or np.any(s == 0):
            raise InputError(f"scale: give 1 or {len(src.columns)} non-zero factors")
        src.scale = s
    return src


class MotionCheck:
    """Is the log static? An Allan analysis needs one: a log that moves gives the
    motion's spectrum, not the sensor's. Running std of the gyro channels (named
    gyr_*, in rad/s): a static MEMS gyro's std at IMU rates is ~0.001-0.01 rad/s
    whatever its offset; hand-held motion gives 0.1-1 rad/s."""

    LIMIT = 0.05  # rad/s

    def __init__(self, columns):
        self.idx = [i for i, c in enumerate(columns) if str(c).startswith("gyr")]
        self.n = 0
        self.s1 = np.zeros(len(self.idx))
        self.s2 = np.zeros(len(self.idx))
        self.ref = None

    def add(self, x) -> None:
        if not self.idx:
            return
        g = np.asarray(x, float)[:, self.idx]
        if self.ref is None and len(g):
            self.ref = g[0].copy()  # shifted sums: no cancellation with a large offset
        d = g - self.ref
        self.n += len(d)
        self.s1 += d.sum(axis=0)
        self.s2 += (d * d).sum(axis=0)

    def warning(self, scale=None):
        if self.n < 2:
            return None
        var = np.maximum(self.s2 / self.n - (self.s1 / self.n) ** 2, 0.0)
        std = np.sqrt(var)
        if scale is not None:
            std = std * np.abs(np.asarray(scale, float)[self.idx])
        worst = float(std.max())
        if worst > self.LIMIT:
            return (f"the gyroscope moves (std {np.degrees(worst):.3g} deg/s): an Allan analysis "
                    f"needs a static recording (the result describes the motion, not the sensor)")
        return None


def allan_from_source(src: Source, taus="octave", max_tau=None, *, rate_given: bool = False,
                      progress: bool = True, memory: int | None = None, threads: int = 1):
    """Streams a Source through the Allan engine. Returns (AllanResult, warnings).
    The rate: the one given, else the time column's mean rate, else the file's."""
    from .allan import DEFAULT_MEMORY, AllanStream

    if src.rate is None:
        raise InputError(f"{src.name}: no time column or rate in the file", Fix("rate", "HZ"))
    stream = AllanStream(len(src.columns), src.rate, taus, max_tau, n=None if src.total is None or
                         src.name.endswith((".csv", ".txt", ".tsv")) else src.total,
                         columns=src.columns, memory=memory or DEFAULT_MEMORY, threads=threads)
    bar = None
    if progress and (src.total is None or src.total > 2_000_000) and sys.stderr.isatty():
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
        bar = Progress(TextColumn("allan {task.description}"), BarColumn(),
                       TextColumn("{task.completed:,.0f} samples"), TimeRemainingColumn(),
                       transient=True)
        bar.start()
        task = bar.add_task(src.name, total=src.total)
    motion = MotionCheck(src.columns if src.si else [])
    try:
        for x, lines in src.numbered_chunks():
            stream.push(x, lines)
            motion.add(x)
            if bar is not None:
                bar.update(task, advance=x.shape[0])
    finally:
        if bar is not None:
            bar.stop()
    warnings = list(src.notes) + list(src.late)
    moving = motion.warning(src.scale)
    if moving:
        warnings.append(moving)
    if src.timing.n:
        w = src.timing.check()
        if w:
            warnings.append(w)
        if not rate_given and src.timing.rate:
            stream.rate = src.timing.rate
    res = stream.result()
    if src.scale is not None:
        res.adev *= src.scale
        res.lo *= src.scale
        res.hi *= src.scale
    return res, warnings
