"""CSV reader: the canonical layout, headers carrying their units (x-io:
`Gyroscope X (deg/s)`), common short names (gx, ax, mx...), or an explicit
column map. Extra columns are ignored."""
from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np

from ..errors import Fix, Hint, InputError
from ..frames import check_frame
from ..recording import SENSOR_COLUMNS, TRUTH_COLUMNS
from . import units
from ._checks import acc_in_g_hint, finish
from .csvtable import CsvTable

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
    """columns: 'gyr_x=gx,acc_x=3,...' (map, names or 0-based indices) or a plain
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


class CsvStream:
    """A CSV log opened for reading in chunks: the head (comment lines, column
    names, units) is read on opening; chunks() yields the data rows as SI arrays.
    read_csv is their concatenation, so a log read whole or in chunks gives the
    same numbers and the same line numbers in every error (io/csvtable.py).

    Attributes: src (file name), meta (what read_csv puts in Recording.meta before
    the checks), frame, has_q (truth quaternion columns), size (bytes)."""

    def __init__(self, path, columns=None, gyr_unit=None, acc_unit=None, mag_unit=None,
                 t_unit=None, rate: float | None = None, frame: str | None = None,
                 require_mag: bool = True, chunk: int | None = None):
        self._table = tab = CsvTable(path, chunk or chunk_rows())
        self.path, self.src, self.size = tab.path, tab.src, tab.size
        src, header_meta, names, has_header = tab.src, tab.meta, tab.names, tab.has_header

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

        if rate is not None and "t" in index:
            raise InputError(f"{src}: has a time column ({names[index['t']]}); rate is for a log "
                             "without one", Fix("rate", "", "drop"))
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
        self._wanted, self._factors = wanted, factors
        self._usecols = [index[c] for c in wanted]
        meta = {"format": "csv", "path": str(self.path), "units": used, "warnings": [],
                "header": header_meta, "columns": {c: names[index[c]] for c in wanted}}
        if "mag_ref_ned" in header_meta:
            meta["mag_ref_ned"] = header_meta["mag_ref_ned"]
        if not require_mag and "mag_x" not in index:
            meta["warnings"].append("no magnetometer columns (mag is NaN)")
        self.meta, self.require_mag = meta, require_mag
        self.frame = check_frame(frame or header_meta.get("frame", "ned"))

    def chunks(self):
        """Yields (t, gyr, acc, mag, q_ref or None, lines) per chunk in SI units; gyr,
        acc, mag (N, 3) with NaN for absent columns, lines the rows' file lines (for
        the messages). Warnings (a truncated last row) go to meta["warnings"]. The
        rows are those of the whole-file reader, in order."""
        row = 0
        warns = self._table.warnings
        for data, lines in self._table.chunks(self._usecols):
            if warns:
                self.meta["warnings"][0:0] = warns  # first, as the whole-file reader had them
                warns.clear()
            n = data.shape[0]
            col = {c: data[:, j] * self._factors[c] if c in self._factors else data[:, j]
                   for j, c in enumerate(self._wanted)}
            t = col["t"] if "t" in col else np.arange(row, row + n) / float(self.rate)
            row += n
            stack = lambda p: np.column_stack(  # noqa: E731
                [col.get(f"{p}_{a}", np.full(n, np.nan)) for a in "xyz"])
            q = np.column_stack([col[c] for c in TRUTH_COLUMNS]) if self.has_q else None
            yield t, stack("gyr"), stack("acc"), stack("mag"), q, lines

    def estimated_rows(self) -> int:
        """Rows in the file, from its size and the first chunk's rows (a progress bar's)."""
        return max(int(self.size / self._table.row_bytes), 1)

    def plausibility(self, gyr, acc, mag) -> None:
        """The unit hints (of the whole log, or of a streamed log's first block)."""
        _plausibility(gyr, acc, mag, self.meta["units"], self.given, self.meta)

    def finish(self, t, gyr, acc, mag, q, lines):
        """The checked Recording of (the concatenation of) every chunk."""
        self.plausibility(gyr, acc, mag)
        return finish(t, gyr, acc, mag, source=self.src, q_ref=q, frame=self.frame, meta=self.meta,
                      mag_optional=not self.require_mag, lines=lines)


def read_csv(path: str | Path, columns=None, gyr_unit=None, acc_unit=None, mag_unit=None,
             t_unit=None, rate: float | None = None, frame: str | None = None,
             require_mag: bool = True):
    """The whole log as a Recording: every chunk of CsvStream, concatenated."""
    s = CsvStream(path, columns, gyr_unit, acc_unit, mag_unit, t_unit, rate, frame, require_mag)
    parts = list(s.chunks())
    cat = lambda i: np.concatenate([p[i] for p in parts])  # noqa: E731
    q = cat(4) if s.has_q else None
    return s.finish(cat(0), cat(1), cat(2), cat(3), q, cat(5))


def _plausibility(gyr, acc, mag, used, given, meta):
    """Hints for unit mistakes the header did not settle (never changes data)."""
    w = meta["warnings"]
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns are caught later
        an = np.nanmedian(np.linalg.norm(acc, axis=1))
        mn = np.nanmedian(np.linalg.norm(mag, axis=1))
        # a repeating magnetometer (slower than the IMU, sample-and-hold) is normal; note its rate
        same = np.all(mag[1:] == mag[:-1], axis=1)
    if used["acc"] == "m/s2" and (h := acc_in_g_hint(an)) is not None:
        w.append(h)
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
