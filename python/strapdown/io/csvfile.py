"""CSV reader: the canonical layout, headers carrying their units (x-io:
`Gyroscope X (deg/s)`), common short names (gx, ax, mx...), or an explicit
column map. Extra columns are ignored."""
from __future__ import annotations

import csv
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


def read_csv(path: str | Path, columns=None, gyr_unit=None, acc_unit=None, mag_unit=None,
             t_unit=None, rate: float | None = None, frame: str | None = None,
             require_mag: bool = True, **_ignored):
    path = Path(path)
    src = path.name
    check_text(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # e.g. 'Gyroscope X (\xb0/s)' from a Windows logger
    header_meta = {}
    lines = []
    lead = 0  # lines before the first non-comment one: error rows are file line numbers
    for raw in text.splitlines():
        s = raw.strip()
        if not lines and (not s or s.startswith("#")):
            lead += 1
        if not s:
            continue
        if s.startswith("#"):
            meta_line(s, header_meta)
            continue
        lines.append(raw)
    if not lines:
        raise InputError(f"{src}: empty file (no header, no data)")
    header_meta = header.parse(header_meta, src)
    delim = _sniff(lines[0])
    first = [c.strip() for c in _split(lines[0], delim)]
    has_header = not all(_is_number(c) for c in first)
    names = first if has_header else [str(i) for i in range(len(first))]
    body = lines[1:] if has_header else lines
    if not body:
        raise InputError(f"{src}: no data rows (only a header)")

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
    has_q = all(c in index for c in TRUTH_COLUMNS)

    wanted = [c for c in CANONICAL if c in index and (c in SENSOR_COLUMNS or has_q)]
    usecols = [index[c] for c in wanted]
    data, warnings = _parse_body(body, delim, usecols, len(names), src, 1 + lead + has_header)
    col = {c: data[:, j] for j, c in enumerate(wanted)}
    n = data.shape[0]

    # units: explicit option > header > SI
    given = {"gyr": gyr_unit, "acc": acc_unit, "mag": mag_unit, "t": t_unit}
    used = {}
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
        for c in cols:
            col[c] = col[c] * f
        used[kind] = units.canonical(u) if u else {"t": "s", "gyr": "rad/s", "acc": "m/s2", "mag": "uT"}[kind]

    t = col["t"] if "t" in col else np.arange(n) / float(rate)
    stack = lambda p: np.column_stack([col.get(f"{p}_{a}", np.full(n, np.nan)) for a in "xyz"])  # noqa: E731
    gyr, acc, mag = stack("gyr"), stack("acc"), stack("mag")
    q = np.column_stack([col[c] for c in TRUTH_COLUMNS]) if has_q else None
    meta = {"format": "csv", "path": str(path), "units": used, "warnings": warnings,
            "header": header_meta, "columns": {c: names[index[c]] for c in wanted}}
    if "mag_ref_ned" in header_meta:
        meta["mag_ref_ned"] = header_meta["mag_ref_ned"]
    if not require_mag and "mag_x" not in index:
        warnings.append("no magnetometer columns (mag is NaN)")
    _plausibility(gyr, acc, mag, used, given, meta)
    fr = frame or header_meta.get("frame", "ned")
    if fr not in ("ned", "enu"):
        raise InputError(f"{src}: unknown frame {fr!r} (ned or enu)")
    return finish(t, gyr, acc, mag, source=src, q_ref=q, frame=fr, meta=meta,
                  mag_optional=not require_mag)


def _parse_body(body, delim, usecols, ncols, src, first_row):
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
            if r == len(body) - 1:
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
