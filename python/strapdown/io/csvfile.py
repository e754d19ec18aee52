"""CSV reader: the canonical layout, headers carrying their units (x-io:
`Gyroscope X (deg/s)`), common short names (gx, ax, mx...), or an explicit
column map. Extra columns are ignored."""
from __future__ import annotations

import csv
import os
import re
import warnings
from pathlib import Path

import numpy as np

from ..errors import Fix, Hint, InputError
from ..recording import SENSOR_COLUMNS, TRUTH_COLUMNS
from . import header, units
from ._checks import finish

CANONICAL = SENSOR_COLUMNS + TRUTH_COLUMNS
_KIND = {"t": "t", **{c: c[:3] for c in CANONICAL[1:10]}}

# normalised header name (lower case, no separators) -> canonical column
_PATTERNS = [
    (re.compile(r"^(t|time|timestamp|times|stamp|sec|seconds|timesec)$"), lambda m: "t"),
    (re.compile(r"^(gyr|gyro|gyroscope|angularvelocity|angvel|omega|rate|g|w)([xyz])$"),
     lambda m: f"gyr_{m.group(2)}"),
    (re.compile(r"^(acc|accel|accelerometer|acceleration|linearacceleration|specificforce|a)([xyz])$"),
     lambda m: f"acc_{m.group(2)}"),
    (re.compile(r"^(mag|magn|magnetometer|magneticfield|compass|m|b)([xyz])$"),
     lambda m: f"mag_{m.group(2)}"),
    (re.compile(r"^(q|quat|quaternion|qref|optquat|ref)([wxyz])$"), lambda m: f"q_{m.group(2)}"),
    (re.compile(r"^(q|quat|quaternion|qref|optquat|ref)([0-3])$"), lambda m: f"q_{'wxyz'[int(m.group(2))]}"),
]
_UNIT_RE = re.compile(r"^(.*?)\s*[\(\[\{]\s*([^\)\]\}]*?)\s*[\)\]\}]\s*$")
_NAN_TEXT = {"", "nan", "-nan", "na", "n/a", "null", "none"}


def split_header(name: str) -> tuple[str, str | None]:
    """'Gyroscope X (deg/s)' -> ('Gyroscope X', 'deg/s')."""
    m = _UNIT_RE.match(name.strip())
    return (m.group(1), m.group(2)) if m else (name.strip(), None)


def canonical_name(name: str) -> str | None:
    base, _ = split_header(name)
    key = re.sub(r"[\s_.\-/]+", "", base.lower())
    for pat, make in _PATTERNS:
        m = pat.match(key)
        if m:
            return make(m)
    return None


def parse_columns(spec) -> tuple[dict, list | None]:
    """--columns: 'gyr_x=gx,acc_x=3,...' (map, names or 0-based indices) or a plain
    list in canonical order 't,gx,gy,gz,ax,...'. Returns (map, ordered list)."""
    if spec is None:
        return {}, None
    if isinstance(spec, dict):
        items = dict(spec)
    else:
        items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec)]
        if any("=" in s for s in items):
            try:
                items = dict(s.split("=", 1) for s in items if s)
            except ValueError:
                raise InputError(f"columns: cannot mix 'name=column' and plain names: {spec!r}")
        else:
            if len(items) not in (10, 14):
                raise InputError(f"columns: give 10 (or 14 with q_w..q_z) columns in the order "
                                 f"{','.join(CANONICAL)}, or name=column pairs; got {len(items)}")
            items = dict(zip(CANONICAL, items))
    out = {}
    for k, v in items.items():
        k = k.strip()
        if k not in CANONICAL:
            raise InputError(f"columns: unknown column {k!r} (known: {', '.join(CANONICAL)})")
        v = str(v).strip()
        out[k] = int(v) if v.lstrip("-").isdigit() else v
    return out, None


def _sniff(line: str) -> str | None:
    counts = {d: line.count(d) for d in (",", ";", "\t")}
    d = max(counts, key=counts.get)
    return d if counts[d] else None  # None: whitespace


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return s.strip().lower() in _NAN_TEXT - {""}


def check_text(path: Path) -> None:
    """Refuses a binary file up front, so its bytes never reach an error message.
    NUL bytes or a high share of bytes that are not UTF-8 mean binary; a Latin-1
    '°' in a header is a few bytes, not a share."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})")
    bad = len(head.decode("utf-8", errors="replace").encode("utf-8")) - len(head)  # ~2 per bad byte
    if b"\0" in head or bad > 0.1 * len(head):
        raise InputError(f"{path.name}: binary data, not a text (CSV) file")


def meta_line(line: str, meta: dict) -> None:
    """A '# key: value' line (io/header.py) into `meta`; other comment lines are ignored."""
    m = re.match(r"#\s*([A-Za-z_][\w ]*?)\s*[:=]\s*(.*)$", line.strip())
    if m:
        meta[m.group(1).strip().lower().replace(" ", "_")] = m.group(2).strip()


def read_head(fh, src: str) -> tuple[dict, str, int]:
    """The leading comment/blank lines of an open CSV: (typed header meta, the first
    other line, lines consumed before it) for the streaming readers."""
    meta, n = {}, 0
    for line in fh:
        s = line.strip()
        if s and not s.startswith("#"):
            return header.parse(meta, src), line, n
        if s:
            meta_line(s, meta)
        n += 1
    return header.parse(meta, src), "", n


def _split(line: str, delim: str | None) -> list[str]:
    if delim is None:
        return line.split()
    return next(csv.reader([line], delimiter=delim))


CHUNK_ROWS = 8192  # rows per chunk of the streaming reader (STRAPDOWN_CSV_CHUNK overrides);
# as fast as 65536 on a 1,000,000-row log, a third of the peak memory


def chunk_rows(default: int = CHUNK_ROWS) -> int:
    """Rows per chunk: STRAPDOWN_CSV_CHUNK (a positive integer) or `default`."""
    v = os.environ.get("STRAPDOWN_CSV_CHUNK")
    if v is None:
        return default
    try:
        n = int(v)
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"STRAPDOWN_CSV_CHUNK must be a positive number of rows, got {v!r}")
    return n


def _blocks(path: Path, size: int):
    """The file's lines in blocks of about `size` bytes, decoded: UTF-8 (a BOM
    dropped), else Latin-1 (e.g. 'Gyroscope X (\xb0/s)' from a Windows logger)."""
    try:
        fh = open(path, "rb")
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})")
    with fh:
        first = True
        while True:
            raw = fh.readlines(size)
            if not raw:
                return
            b = b"".join(raw)
            if first and b.startswith(b"\xef\xbb\xbf"):
                b = b[3:]
            first = False
            try:
                yield b.decode("utf-8").splitlines()
            except UnicodeDecodeError:
                yield b.decode("latin-1").splitlines()


class CsvStream:
    """A CSV log opened for reading in chunks: the head (comment lines, column
    names, units) is read on opening; chunks() yields the data rows as SI arrays.
    read_csv is their concatenation, so a log read whole or in chunks gives the
    same numbers and the same row numbers in every error.

    Attributes: src (file name), meta (what read_csv puts in Recording.meta before
    the checks), frame, has_q (truth quaternion columns), size (bytes)."""

    def __init__(self, path, columns=None, gyr_unit=None, acc_unit=None, mag_unit=None,
                 t_unit=None, rate: float | None = None, frame: str | None = None,
                 require_mag: bool = True, chunk: int | None = None):
        path = Path(path)
        self.path, self.src = path, path.name
        src = self.src
        check_text(path)
        self.size = path.stat().st_size
        self._chunk = chunk or chunk_rows()
        header_meta, lead, first_line = {}, 0, None
        self._lines = self._data_lines()
        for kind, item in self._lines:
            if kind == "comment":
                meta_line(item, header_meta)
                lead += 1
            elif kind == "blank":
                lead += 1
            else:
                first_line = item
                break
        if first_line is None:
            raise InputError(f"{src}: empty file (no header, no data)")
        header_meta = header.parse(header_meta, src)
        delim = _sniff(first_line)
        first = [c.strip() for c in _split(first_line, delim)]
        has_header = not all(_is_number(c) for c in first)
        names = first if has_header else [str(i) for i in range(len(first))]
        self._pending = [] if has_header else [first_line]
        self._rows = self._row_chunks()
        self._first = next(self._rows, None)
        if self._first is None or not self._first[0]:
            raise InputError(f"{src}: no data rows (only a header)")
        self._row_bytes = sum(len(x) + 1 for x in self._first[0]) / len(self._first[0])

        # map canonical column -> index in the file
        user_map, _ = parse_columns(columns)
        col_units: dict[str, str | None] = {}
        index: dict[str, int] = {}
        if has_header:
            for i, name in enumerate(names):
                c = canonical_name(name)
                if c is not None and c not in index:
                    index[c] = i
                    col_units[c] = split_header(name)[1]
        elif not user_map:
            if len(names) in (10, 14):
                index = {c: i for i, c in enumerate(CANONICAL[:len(names)])}
            else:
                raise InputError(f"{src}: no header and {len(names)} columns (canonical order: "
                                 f"{','.join(CANONICAL)})", Fix("columns", "", "name them with"))
        for c, v in user_map.items():
            if isinstance(v, int):
                if not 0 <= v < len(names):
                    raise InputError(f"columns: {c}={v} is outside the file's {len(names)} columns")
                index[c] = v
            else:
                hits = [i for i, n in enumerate(names) if n == v or split_header(n)[0] == v]
                if not hits:
                    raise InputError(f"columns: {c}={v!r} not in the header ({', '.join(names)})")
                index[c] = hits[0]
            col_units[c] = split_header(names[index[c]])[1] if has_header else None

        if rate is None and "t" not in index and "rate" in header_meta:
            rate = header_meta["rate"]
        need = ["t"] * (rate is None) + CANONICAL[1:7] + (CANONICAL[7:10] if require_mag else [])
        missing = [c for c in need if c not in index]
        if missing:
            found = ", ".join(names[:16]) + (", ..." if len(names) > 16 else "")
            if missing == ["t"]:  # a log without time stamps: its rate gives them
                raise InputError(f"{src}: no time column (found: {found})", Fix("rate", "HZ"))
            raise InputError(f"{src}: missing column(s) {', '.join(missing)} (found: {found})",
                             Fix("columns", "", "name them with"))
        self.has_q = all(c in index for c in TRUTH_COLUMNS)
        wanted = [c for c in CANONICAL if c in index and (c in SENSOR_COLUMNS or self.has_q)]

        # units: explicit option > header > SI
        given = {"gyr": gyr_unit, "acc": acc_unit, "mag": mag_unit, "t": t_unit}
        used, factors = {}, {}
        for kind in ("t", "gyr", "acc", "mag"):
            cols = [c for c in wanted if _KIND.get(c) == kind]
            if given[kind] is not None:
                u = given[kind]
            else:
                hdr = {col_units.get(c) for c in cols} - {None}
                if len(hdr) > 1:
                    raise InputError(f"{src}: {kind} columns disagree on units ({', '.join(sorted(hdr))})")
                u = hdr.pop() if hdr else header_meta.get("units", {}).get(kind)
            f = units.factor(kind, u)
            factors.update({c: f for c in cols})
            used[kind] = units.canonical(u) if u else {"t": "s", "gyr": "rad/s", "acc": "m/s2",
                                                       "mag": "uT"}[kind]
        self.given, self.rate = given, rate
        self._delim, self._ncols, self._wanted, self._factors = delim, len(names), wanted, factors
        self._usecols = [index[c] for c in wanted]
        self._first_row = 1 + lead + has_header
        meta = {"format": "csv", "path": str(path), "units": used, "warnings": [],
                "header": header_meta, "columns": {c: names[index[c]] for c in wanted}}
        if "mag_ref_ned" in header_meta:
            meta["mag_ref_ned"] = header_meta["mag_ref_ned"]
        if not require_mag and "mag_x" not in index:
            meta["warnings"].append("no magnetometer columns (mag is NaN)")
        self.meta, self.require_mag = meta, require_mag
        fr = frame or header_meta.get("frame", "ned")
        if fr not in ("ned", "enu"):
            raise InputError(f"{src}: unknown frame {fr!r} (ned or enu)")
        self.frame = fr

    def _data_lines(self):
        # ("comment" | "blank" | "data", line) for every line of the file, in order
        for block in _blocks(self.path, min(max(128 * self._chunk, 1 << 16), 1 << 22)):
            for raw in block:
                s = raw.strip()
                if not s:
                    yield "blank", raw
                elif s.startswith("#"):
                    yield "comment", s
                else:
                    yield "data", raw

    def _row_chunks(self):
        # (data lines, is_last) in chunks of self._chunk rows; comment and blank lines
        # after the head are skipped (row numbers count data rows, as the whole-file
        # reader always has); one chunk is read ahead to know the last
        buf = self._pending
        ready = None
        for kind, raw in self._lines:
            if kind != "data":
                continue
            buf.append(raw)
            if len(buf) == self._chunk:
                if ready is not None:
                    yield ready, False
                ready, buf = buf, []
        if ready is not None:
            if buf:
                yield ready, False
                ready = buf
            yield ready, True
        else:
            yield buf, True

    def chunks(self):
        """Yields (t, gyr, acc, mag, q_ref or None) per chunk in SI units; gyr, acc,
        mag (N, 3) with NaN for absent columns. Warnings (a truncated last row) go to
        meta["warnings"]. The rows are those of the whole-file reader, in order."""
        if self._first is None:
            raise InputError(f"{self.src}: the stream was read already")
        chunk, self._first = self._first, None
        row = 0
        for lines, last in _chain(chunk, self._rows):
            if not lines:
                break
            data, warns = _parse_body(lines, self._delim, self._usecols, self._ncols, self.src,
                                      self._first_row + row, last)
            self.meta["warnings"][0:0] = warns  # first, as the whole-file reader had them
            n = data.shape[0]
            col = {c: data[:, j] * self._factors[c] if c in self._factors else data[:, j]
                   for j, c in enumerate(self._wanted)}
            t = col["t"] if "t" in col else np.arange(row, row + n) / float(self.rate)
            row += len(lines)
            stack = lambda p: np.column_stack(  # noqa: E731
                [col.get(f"{p}_{a}", np.full(n, np.nan)) for a in "xyz"])
            q = np.column_stack([col[c] for c in TRUTH_COLUMNS]) if self.has_q else None
            yield t, stack("gyr"), stack("acc"), stack("mag"), q

    def estimated_rows(self) -> int:
        """Rows in the file, from its size and the first chunk's rows (a progress bar's)."""
        return max(int(self.size / self._row_bytes), 1)

    def plausibility(self, gyr, acc, mag) -> None:
        """The unit hints (of the whole log, or of a streamed log's first block)."""
        _plausibility(gyr, acc, mag, self.meta["units"], self.given, self.meta)

    def finish(self, t, gyr, acc, mag, q):
        """The checked Recording of (the concatenation of) every chunk."""
        self.plausibility(gyr, acc, mag)
        return finish(t, gyr, acc, mag, source=self.src, q_ref=q, frame=self.frame, meta=self.meta,
                      mag_optional=not self.require_mag)


def _chain(first, rest):
    yield first
    yield from rest


def read_csv(path: str | Path, columns=None, gyr_unit=None, acc_unit=None, mag_unit=None,
             t_unit=None, rate: float | None = None, frame: str | None = None,
             require_mag: bool = True, **_ignored):
    """The whole log as a Recording: every chunk of CsvStream, concatenated."""
    s = CsvStream(path, columns, gyr_unit, acc_unit, mag_unit, t_unit, rate, frame, require_mag)
    parts = list(s.chunks())
    cat = lambda i: np.concatenate([p[i] for p in parts])  # noqa: E731
    q = cat(4) if s.has_q else None
    return s.finish(cat(0), cat(1), cat(2), cat(3), q)


def _parse_body(body, delim, usecols, ncols, src, first_row, last=True):
    """Fast path: numpy's C parser on the used columns. On any irregularity, a
    row-by-row parse that names the row and column at fault."""
    try:
        with np.errstate(all="ignore"):
            data = np.loadtxt(body, delimiter=delim, usecols=usecols, ndmin=2, dtype=float,
                              comments=None)
        return data, []
    except ValueError:
        pass
    warnings = []
    out = np.full((len(body), len(usecols)), np.nan)
    keep = len(body)
    for r, line in enumerate(body):
        fields = _split(line, delim)
        if len(fields) <= max(usecols):
            if last and r == len(body) - 1:
                warnings.append(f"last row {first_row + r} is truncated and was dropped")
                keep = r
                break
            raise InputError(f"{src}: row {first_row + r} has {len(fields)} fields, expected {ncols}")
        for j, c in enumerate(usecols):
            s = fields[c].strip()
            try:
                out[r, j] = float(s)
            except ValueError:
                if s.lower() not in _NAN_TEXT:
                    raise InputError(f"{src}: row {first_row + r}, column {c + 1}: not a number: {s[:30]!r}")
    return out[:keep], warnings


def _plausibility(gyr, acc, mag, used, given, meta):
    """Hints for unit mistakes the header did not settle (never changes data)."""
    w = meta["warnings"]
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns are caught later
        an = np.nanmedian(np.linalg.norm(acc, axis=1))
        mn = np.nanmedian(np.linalg.norm(mag, axis=1))
        # a repeating magnetometer (slower than the IMU, sample-and-hold) is normal; note its rate
        same = np.all(mag[1:] == mag[:-1], axis=1)
    if np.isfinite(an) and 0.5 < an < 1.5 and used["acc"] == "m/s2":
        w.append(Hint(f"accelerometer norm is {an:.2f} m/s2", "if it is in g", Fix("acc_unit", "g", "pass")))
    if np.isfinite(an) and an > 50 and used["acc"] == "g":
        w.append(Hint(f"accelerometer norm is {an / units.G0:.1f} g", "if it is in m/s2",
                      Fix("acc_unit", "g", "drop")))
    if np.isfinite(mn) and mn > 1000 and used["mag"] == "uT":
        w.append(Hint(f"magnetometer norm is {mn:.0f} uT", "if it is in nT", Fix("mag_unit", "nT", "pass")))
    if np.isfinite(mn) and mn < 2 and used["mag"] == "uT":
        w.append(Hint(f"magnetometer norm is {mn:.3g} uT", "if it is in gauss", Fix("mag_unit", "G", "pass")))
    if len(same):
        frac = float(same.mean())
        meta["mag_repeat_fraction"] = frac
        if frac > 0.2:
            meta["mag_update_fraction"] = 1.0 - frac
