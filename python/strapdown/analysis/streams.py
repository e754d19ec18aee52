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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..errors import Fix, InputError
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
    """Streaming check of a time column: gaps, non-increasing steps, jitter."""
    nominal: float | None = None
    n: int = 0
    t0: float | None = None
    t_last: float | None = None
    sum_dev2: float = 0.0
    steps: int = 0
    gaps: int = 0
    backwards: int = 0
    worst: tuple = (0.0, 0.0)  # (dt, t)

    def push(self, t: np.ndarray) -> None:
        t = np.asarray(t, float).ravel()
        if t.size == 0:
            return
        if not np.all(np.isfinite(t)):
            i = int(np.flatnonzero(~np.isfinite(t))[0])
            raise InputError(f"time column: non-finite value at sample {self.n + i}")
        full = t if self.t_last is None else np.concatenate([[self.t_last], t])
        dt = np.diff(full)
        if self.t0 is None:
            self.t0 = float(t[0])
        if self.nominal is None and dt.size:
            pos = dt[dt > 0]
            self.nominal = float(np.median(pos)) if pos.size else None
        if dt.size and self.nominal:
            bad = dt > GAP_FACTOR * self.nominal
            self.gaps += int(bad.sum())
            self.backwards += int((dt <= 0).sum())
            k = int(np.argmax(dt))
            if dt[k] > self.worst[0]:
                self.worst = (float(dt[k]), float(full[k]))
            ok = dt[~bad & (dt > 0)]
            self.sum_dev2 += float(((ok - self.nominal) ** 2).sum())
            self.steps += ok.size
        self.n += t.size
        self.t_last = float(t[-1])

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
            raise InputError(f"time column: {self.backwards} non-increasing step(s): "
                             f"duplicated or reordered samples")
        if self.gaps:
            raise InputError(f"time column: {self.gaps} gap(s) longer than {GAP_FACTOR:g} x the "
                             f"{self.nominal:.6g} s step (largest {self.worst[0]:.6g} s at t = "
                             f"{self.worst[1]:.6g} s); the Allan variance needs evenly spaced "
                             f"samples: analyse the pieces separately")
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
    _chunks: Callable[[], Iterator[tuple[np.ndarray, np.ndarray | None]]]
    scale: np.ndarray | None = None  # per-channel factor applied to the deviations (raw counts)
    timing: TimeCheck = field(default_factory=TimeCheck)
    select_idx: list | None = None
    notes: list = field(default_factory=list)  # warnings known from the file itself
    si: bool = False  # columns named from the data's own labels, in SI units (not raw counts)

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
                      [base[i] for i in idx], list(self.notes), self.si)

    def chunks(self) -> Iterator[np.ndarray]:
        for x, t in self._chunks():
            if t is not None:
                self.timing.push(t)
            if self.select_idx is not None:
                x = x[:, self.select_idx]
            yield x


def _sensor_names(names: list[str], given) -> list[str]:
    if given is None:
        return default_names(len(names)) if all(n.startswith("ch") for n in names) else names
    given = [s.strip() for s in (given.split(",") if isinstance(given, str) else given)]
    if len(given) != len(names):
        raise InputError(f"names: {len(given)} names for {len(names)} channels")
    return given


def _bad_line(name, lines, row0, delim, usecols, err) -> str:
    """The same words as the CSV reader's (io/csvfile.py): the file's line number,
    the 1-based column, the text that is not a number."""
    for r, line in enumerate(lines):
        fields = line.rstrip("\r\n").split(delim) if delim else line.split()
        if len(fields) <= max(usecols):
            return f"{name}: row {row0 + r + 1} has {len(fields)} fields, expected {max(usecols) + 1}"
        for c in usecols:
            text = fields[c].strip()
            try:
                float(text)
            except ValueError:
                return f"{name}: row {row0 + r + 1}, column {c + 1}: not a number: {text[:30]!r}"
    return f"{name}: unreadable rows {row0 + 1}-{row0 + len(lines)}: {str(err).splitlines()[0]}"


def _open_csv(path: Path, rate: float | None, chunk_rows: int) -> Source:
    from ..io import csvfile, units

    csvfile.check_text(path)
    try:
        fh = open(path, "r", encoding="utf-8-sig", errors="replace")
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})")
    with fh:
        meta, head, skip = csvfile.read_head(fh, path.name)
        second = fh.readline()
    if not head.strip():
        raise InputError(f"{path.name}: empty file")
    hunits = meta.get("units", {})
    delim = csvfile._sniff(head)
    cells = csvfile._split(head.strip(), delim)
    has_header = not all(csvfile._is_number(c) for c in cells)
    tcol, cols, names, factors = None, [], [], []
    if has_header:
        for i, cell in enumerate(cells):
            canon = csvfile.canonical_name(cell)
            _, unit = csvfile.split_header(cell)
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
            names = [cells[i].strip() or f"ch{i}" for i in cols]
            factors = [1.0] * len(cols)
    else:
        cols = list(range(len(cells)))
        names = default_names(len(cols))
        factors = [1.0] * len(cols)
    if not second.strip():
        raise InputError(f"{path.name}: no data rows")
    ncols = len(cells)
    usecols = ([tcol] if tcol is not None else []) + cols
    fac = np.asarray(factors, float)
    def gen():
        with open(path, "r", encoding="utf-8-sig", errors="replace") as f:
            for _ in range(skip + has_header):
                f.readline()
            row0 = skip + has_header
            while True:
                lines = f.readlines(chunk_rows * 16 * ncols)
                if not lines:
                    return
                try:
                    a = np.loadtxt(lines, delimiter=delim, usecols=usecols, ndmin=2, dtype=float)
                except ValueError as e:
                    raise InputError(_bad_line(path.name, lines, row0, delim, usecols, e)) from None
                row0 += len(lines)
                if tcol is not None:
                    yield a[:, 1:] * fac, a[:, 0] * tfac
                else:
                    yield a * fac, None

    size = path.stat().st_size
    total = None
    if second.strip():
        total = max(int(size / max(len(second), 1)), 1)  # estimate for the progress bar
    if rate is None and tcol is None:
        rate = meta.get("rate")  # the '# rate:' line of a log without time stamps
    src = Source(path.name, names, rate, total, gen, si=has_header)
    _unit_hint(src, path, skip + has_header, delim, cols, names, factors)
    if tcol is not None and rate is None:
        # nominal rate from the head of the file (the grid needs it up front)
        a = np.loadtxt(_head_lines(path, skip + has_header, 2000), delimiter=delim, usecols=[tcol], ndmin=1)
        dt = np.diff(a * tfac)
        dt = dt[dt > 0]
        if dt.size:
            src.rate = float(1.0 / np.median(dt))
        else:
            raise InputError(f"{path.name}: the time column does not advance ({a.size} row(s) at the "
                             f"start of the file)", Fix("rate", "HZ"))
    return src


def _unit_hint(src: Source, path: Path, skip: int, delim, cols, names, factors) -> None:
    """The CSV reader's hint for an accelerometer in g read as m/s^2 (static log: norm ~1)."""
    acc = [i for i, nm in enumerate(names) if nm.startswith("acc_")]
    if len(acc) != 3 or any(factors[i] != 1.0 for i in acc):
        return
    try:
        a = np.loadtxt(_head_lines(path, skip, 200), delimiter=delim,
                       usecols=[cols[i] for i in acc], ndmin=2)
    except ValueError:
        return  # the full read names the bad row
    n = float(np.nanmedian(np.linalg.norm(a, axis=1))) if a.size else float("nan")
    if 0.5 < n < 1.5:
        src.notes.append(f"accelerometer norm is {n:.2f} m/s2: if it is in g, the acc results "
                         f"are 9.81 times too small (label the header 'acc_x (g)')")


def _head_lines(path: Path, skip: int, n: int) -> list[str]:
    with open(path, "r", encoding="utf-8-sig", errors="replace") as f:
        for _ in range(skip):
            f.readline()
        out = []
        for line in f:
            if line.strip() and not line.lstrip().startswith("#"):
                out.append(line)
            if len(out) >= n:
                break
    return out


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
            yield np.asarray(a[i:i + chunk_rows], dtype=np.float64), None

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
                    yield a, None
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
            yield x[i:i + CHUNK_ROWS], t[i:i + CHUNK_ROWS]

    rate = float(rec.meta.get("rate") or rec.rate)
    src = Source(path.name, names, rate, len(t), gen, si=True)
    if rec.movement is not None and np.any(rec.movement):
        src.notes.append(f"{100 * np.mean(rec.movement):.0f}% of the samples are marked as moving: "
                         f"the noise model assumes a static recording")
    return src


def open_source(path, fmt: str = "auto", channels: int | None = None, rate: float | None = None,
                names=None, scale=None, chunk_rows: int = CHUNK_ROWS) -> Source:
    """Opens IN for streaming. fmt: auto (by extension), csv, npy, mat (BROAD
    and anything else strapdown.io.load reads), f32le, f64le, i16le (raw
    interleaved little-endian rows; path '-' is stdin). names: channel names
    for npy/raw. scale: factor(s) turning raw values into SI units (applied
    to the deviations, so integer counts are still summed exactly)."""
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
        src = _open_raw(path, fmt, channels, rate, names, chunk_rows)
    else:
        p = Path(path)
        if not p.exists():
            raise InputError(f"{path}: no such file")
        if fmt == "csv":
            src = _open_csv(p, rate, chunk_rows)
        elif fmt == "npy":
            src = _open_npy(p, rate, names, chunk_rows)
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
        for x in src.chunks():
            stream.push(x)
            motion.add(x)
            if bar is not None:
                bar.update(task, advance=x.shape[0])
    finally:
        if bar is not None:
            bar.stop()
    warnings = list(src.notes)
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
