"""Validation shared by every reader: one place decides what is bad input."""
from __future__ import annotations

import warnings as pywarnings

import numpy as np

from ..errors import Fix, Hint, InputError
from ..recording import Recording

GAP_FACTOR = 1.5  # a step longer than this times the median step is a gap


def where(word: str, pos, limit: int = 5) -> str:
    """'line 12' / 'lines 3, 4, ...' (file lines) or 'sample 11' (0-based, data without
    lines): how every reader names a row in a message."""
    pos = list(pos)
    shown = ", ".join(str(int(i)) for i in pos[:limit]) + (", ..." if len(pos) > limit else "")
    return f"{word}{'s' if len(pos) > 1 else ''} {shown}"


class Checks:
    """finish()'s checks over a log read in chunks: add() each chunk in order, then
    raise_errors() and meta(). One chunk (finish) or many give the same messages,
    rows and counts; memory does not grow with the length (the time steps are
    kept as distinct values with counts, for their exact median).

    Messages name a row by its file line (add(..., lines=) from a CSV), else by its
    0-based sample index."""

    def __init__(self, source: str, mag_optional: bool = False):
        self.source, self.mag_optional = source, mag_optional
        self.n = 0
        self.t_first = self.t_last = None
        self.bad_t, self.bad_t_idx = 0, []
        self.back, self.back_first = 0, None
        self.nan_rows = {"gyr": 0, "acc": 0, "mag": 0}
        self.nan_any, self.nan_idx = 0, []
        self.ga_ok = False
        self.steps = _Steps()
        self.word = "sample"

    def add(self, t, gyr, acc, mag, lines=None):
        """One chunk: returns (t, gyr, acc, mag) as float arrays, inf read as NaN.
        lines: the rows' file lines (a CSV's), for the messages."""
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        n, i0 = len(t), self.n
        if lines is not None:
            self.word = "line"
            pos = np.asarray(lines, dtype=np.int64)
            if pos.shape != (n,):
                raise InputError(f"{self.source}: {pos.size} line numbers for {n} rows")
        else:
            pos = np.arange(i0, i0 + n)
        arrays = {"gyr": gyr, "acc": acc, "mag": mag}
        for k, a in arrays.items():
            a = np.ascontiguousarray(a, dtype=float)
            if a.shape != (n, 3):
                raise InputError(f"{self.source}: {k} has shape {a.shape}, expected ({n}, 3)")
            if np.isinf(a).any():
                a = np.where(np.isinf(a), np.nan, a)  # an overflowed reading is a missing one
            arrays[k] = a
        if n == 0:
            return t, arrays["gyr"], arrays["acc"], arrays["mag"]
        bad = np.flatnonzero(~np.isfinite(t))
        self.bad_t += len(bad)
        self.bad_t_idx += pos[bad[:6 - len(self.bad_t_idx)]].tolist()
        # steps, the one into this chunk first: step j is from sample j to j + 1
        dt = np.diff(t) if self.t_last is None else np.diff(np.concatenate([[self.t_last], t]))
        j0 = i0 if self.t_last is None else i0 - 1
        back = np.flatnonzero(dt < 0)
        if len(back) and self.back_first is None:
            b = back[0]
            ext = t if self.t_last is None else np.concatenate([[self.t_last], t[:b + 1]])
            # the row that goes back: b + 1 of the chunk, b of it after the previous chunk
            self.back_first = (int(pos[b + 1 if self.t_last is None else b]), float(ext[b]),
                               float(ext[b + 1]))
        self.back += len(back)
        if not self.bad_t and not self.back:
            self.steps.add(dt, j0)
        nan_any = np.zeros(n, bool)
        for k, a in arrays.items():
            m = ~np.isfinite(a).all(axis=1)
            self.nan_rows[k] += int(m.sum())
            nan_any |= m
        self.nan_any += int(nan_any.sum())
        if len(self.nan_idx) < 20:
            self.nan_idx += (np.flatnonzero(nan_any)[:20 - len(self.nan_idx)] + i0).tolist()
        ga_ok = np.isfinite(arrays["gyr"]).all(axis=1) & np.isfinite(arrays["acc"]).all(axis=1)
        self.ga_ok = self.ga_ok or bool(ga_ok.any())
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        self.n += n
        return t, arrays["gyr"], arrays["acc"], arrays["mag"]

    @property
    def failed(self) -> bool:
        """A time error is pending: raise_errors() will raise (once all is read, so that
        it counts every bad row as the whole-file check does)."""
        return bool(self.bad_t or self.back)

    def raise_errors(self) -> None:
        src, n = self.source, self.n
        if n == 0:
            raise InputError(f"{src}: no data rows")
        if self.bad_t:
            raise InputError(f"{src}: {self.bad_t} row(s) with no valid time "
                             f"({where(self.word, self.bad_t_idx)})")
        if self.back:
            i, ta, tb = self.back_first
            raise InputError(f"{src}: time goes backwards at {self.word} {i} ({ta:.6g} s -> "
                             f"{tb:.6g} s; {self.back} such step(s))")
        if n > 1 and self.t_last == self.t_first:
            raise InputError(f"{src}: time does not advance (all {n} rows at t = {self.t_first:.6g} s)")
        if not self.ga_ok or (self.nan_any == n and not self.mag_optional):
            raise InputError(f"{src}: no row with finite gyroscope, accelerometer"
                             f"{'' if self.mag_optional else ' and magnetometer'} values ({n} rows)")

    def median_step(self) -> float:
        return self.steps.median()

    def meta(self) -> dict:
        """What finish() puts in Recording.meta: NaN rows, gaps, duplicate times."""
        out = {"nan_rows": {**self.nan_rows, "any": self.nan_any}}
        if self.nan_any:
            out["nan_row_index"] = list(self.nan_idx)
        out["gaps"] = self.steps.gaps()
        out["duplicate_times"] = self.steps.zeros()
        return out


class _Steps:
    """The time steps of a log as distinct values with counts (exact median, gaps)
    and the positions of the long ones (rows of the first gaps)."""

    KEEP = 10000  # positions of long steps kept (only the first 20 gaps are reported)

    def __init__(self):
        self.vals = np.empty(0)
        self.counts = np.empty(0, np.int64)
        self.guess = None                       # the first chunk's gap threshold
        self.long = np.empty(0, np.int64), np.empty(0)

    def add(self, dt: np.ndarray, j0: int) -> None:
        if not len(dt):
            return
        v, c = np.unique(dt, return_counts=True)
        if len(self.vals):
            allv = np.concatenate([self.vals, v])
            self.vals, inv = np.unique(allv, return_inverse=True)
            self.counts = np.bincount(inv, np.concatenate([self.counts, c]),
                                      len(self.vals)).astype(np.int64)
        else:
            self.vals, self.counts = v, c.astype(np.int64)
        if self.guess is None:
            self.guess = _threshold(float(np.median(dt)))
        i = np.flatnonzero(dt > self.guess)
        room = self.KEEP - len(self.long[0])
        if room > 0 and len(i):
            i = i[:room]
            self.long = (np.concatenate([self.long[0], i + j0]), np.concatenate([self.long[1], dt[i]]))

    def median(self) -> float:
        total = int(self.counts.sum())
        if not total:
            return 0.0
        cum = np.cumsum(self.counts)
        lo = self.vals[np.searchsorted(cum, (total - 1) // 2 + 1)]
        if total % 2:
            return float(lo)
        hi = self.vals[np.searchsorted(cum, total // 2 + 1)]
        return float(np.mean([lo, hi]))

    def zeros(self) -> int:
        return int(self.counts[self.vals == 0].sum())

    def gaps(self, factor: float = None) -> dict:
        if not len(self.vals):
            return {"count": 0, "threshold_s": None, "max_dt_s": None, "missing_s": 0.0, "rows": []}
        med = self.median()
        thr = (factor or GAP_FACTOR) * med
        sel = self.vals > thr if med > 0 else self.vals > 0
        pos, val = self.long
        rows = pos[val > thr if med > 0 else val > 0][:20]
        return {
            "count": int(self.counts[sel].sum()),
            "threshold_s": thr,
            "median_dt_s": med,
            "max_dt_s": float(self.vals[-1]),
            "missing_s": float(((self.vals[sel] - med) * self.counts[sel]).sum()),
            "rows": [int(i) + 2 for i in rows],  # 1-based data row after the gap
        }


def _threshold(med: float) -> float:
    # positions kept: those above the gap threshold of the first chunk (med <= 0: any step)
    return GAP_FACTOR * med if med > 0 else 0.0


def finish(t, gyr, acc, mag, *, source: str, q_ref=None, movement=None, frame="ned",
           meta: dict | None = None, mag_optional: bool = False, checks: Checks | None = None,
           hints_from=None, lines=None) -> Recording:
    """Checks the arrays and builds the Recording. Raises InputError on bad input
    (naming rows by `lines`, their file lines, when given; else by sample index).

    Policy: NaN in t is rejected; NaN sensor rows are kept (the filters predict
    through them) and counted in meta["nan_rows"]; a file without one finite
    sensor row is rejected; time must not go backwards; gaps are reported.
    """
    meta = dict(meta or {})
    meta.setdefault("source", source)
    c = Checks(source, mag_optional)
    t, gyr, acc, mag = c.add(t, gyr, acc, mag, lines)
    c.raise_errors()
    meta.update(c.meta())
    n = len(t)
    meta.setdefault("warnings", []).extend(time_hints(t, gyr, acc, mag, c.median_step(), meta))
    if q_ref is not None:
        q_ref = np.ascontiguousarray(q_ref, dtype=float)
        if q_ref.shape != (n, 4):
            raise InputError(f"{source}: reference quaternion has shape {q_ref.shape}, expected ({n}, 4)")
    if movement is not None:
        movement = np.asarray(movement).reshape(-1).astype(bool)
        if movement.shape != (n,):
            raise InputError(f"{source}: movement mask has {movement.size} entries, expected {n}")
    return Recording(t, gyr, acc, mag, q_ref, movement, frame, meta)


def time_hints(t, gyr, acc, mag, med: float, meta: dict) -> list:
    """The time-unit and gyro-unit hints (for a streamed log: from its first block)."""
    out = []
    n = len(t)
    if n > 50 and med >= 0.5:
        # IMUs sample at 10 Hz and more: a step of seconds is time in ms read as s
        out.append(Hint(f"median time step is {med:.4g} s ({1 / med:.3g} Hz)",
                        "if time is in ms", Fix("t_unit", "ms", "pass")))
        return out  # (time in ms also makes the gyro look wrong: that hint waits for the time's)
    hint = gyro_unit_hint(t, gyr, acc, mag, unit=meta.get("units", {}).get("gyr", "rad/s"))
    if hint:
        out.append(hint)
    return out


def gyro_unit_hint(t, gyr, acc, mag, window: float = 0.2, min_deg: float = 5.0,
                   unit: str = "rad/s"):
    """The one check of the gyro's unit: from the data's own rotation (_turn_ratio_hint),
    else, with too little rotation to judge, a median rate no IMU log has in rad/s."""
    hint = _turn_ratio_hint(t, gyr, acc, mag, window, min_deg)
    if hint is None and unit == "rad/s" and len(gyr):
        with np.errstate(all="ignore"), pywarnings.catch_warnings():
            pywarnings.simplefilter("ignore", RuntimeWarning)
            gn = float(np.nanmedian(np.linalg.norm(gyr, axis=1)))
        if np.isfinite(gn) and gn > 5:
            hint = Hint(f"gyroscope median rate is {gn:.3g} rad/s", "if it is in deg/s",
                        Fix("gyr_unit", "deg/s", "pass"))
    return hint


def _turn_ratio_hint(t, gyr, acc, mag, window: float, min_deg: float):
    """A gyro in the wrong unit, from the data itself: over windows of `window` s
    in which the accelerometer's or magnetometer's direction turns by more than
    `min_deg`, the rotation integrated from the gyro is compared with the smaller
    of the two vectors' turns (a rotation about a vector does not turn it, motion
    or a magnet turns only one). Right units give a ratio of 0.4-0.9 on BROAD and
    the x-io log, deg/s read as rad/s 0.01, rad/s read as deg/s 25-50. Returns
    a one-line hint or None (too little rotation to judge)."""
    n = len(t)
    if n < 3:
        return None
    dt = np.diff(t)
    med = float(np.median(dt))
    if not med > 0:
        return None
    k = max(1, int(round(window / med)))
    i = np.arange(0, n - k, k)
    if len(i) < 20:
        return None
    steps = np.concatenate([[med], dt])[:, None]
    turned = np.cumsum(np.where(np.isfinite(gyr), gyr, 0.0) * steps, axis=0)
    g = np.linalg.norm(turned[i + k] - turned[i], axis=1)
    seen = []
    with np.errstate(all="ignore"), pywarnings.catch_warnings():
        pywarnings.simplefilter("ignore", RuntimeWarning)  # windows with neither vector: NaN
        for v in (acc, mag):
            u = v / np.linalg.norm(v, axis=1, keepdims=True)
            seen.append(np.arccos(np.clip(np.sum(u[i] * u[i + k], axis=1), -1.0, 1.0)))
        both = np.vstack(seen)
        th = np.where(np.isfinite(both).all(axis=0), both.min(axis=0), np.nanmax(both, axis=0))
    sel = np.isfinite(th) & (th > np.radians(min_deg)) & np.isfinite(g)
    if sel.sum() < 20:
        return None
    ratio = float(th[sel].sum() / max(g[sel].sum(), 1e-300))
    if ratio < 0.08:
        return Hint(f"the gyroscope turns {1 / ratio:.0f}x more than the accelerometer/magnetometer "
                    "directions do", "if it is in deg/s", Fix("gyr_unit", "deg/s", "pass"))
    if ratio > 5.0:
        return Hint(f"the gyroscope turns {ratio:.0f}x less than the accelerometer/magnetometer "
                    "directions do", "if it is in rad/s", Fix("gyr_unit", "deg/s", "drop"))
    return None


def acc_in_g_hint(norm: float) -> Hint | None:
    """An accelerometer in g read as m/s^2 (its median norm about 1): the one wording,
    for every reader."""
    if np.isfinite(norm) and 0.5 < norm < 1.5:
        return Hint(f"accelerometer norm is {norm:.2f} m/s2", "if it is in g", Fix("acc_unit", "g", "pass"))
    return None


def frame_hint(t, acc, frame: str, seconds: float = 1.0) -> Hint | None:
    """A sensor whose first second reads gravity on +z (z up) in a z-down frame (NED), or
    on -z in ENU: roll sits at +-180 deg and flips with noise. One line, with the fix."""
    sel = np.asarray(t) <= t[0] + seconds
    a = acc[sel][np.all(np.isfinite(acc[sel]), axis=1)]
    if not len(a):
        return None
    m = np.median(a, axis=0)
    g = float(np.linalg.norm(m))
    if not g > 0 or abs(m[2]) < 0.9 * g:
        return None  # not level at the start: nothing to say
    z_up = m[2] > 0  # specific force points up: +z reads +g when z is up
    if frame == "ned" and z_up:
        return Hint("at rest the accelerometer reads +1 g on z: the sensor's z axis points up, "
                    "so in NED roll sits at +-180 deg", "if the sensor is z-up",
                    Fix("frame", "enu", "pass"))
    if frame == "enu" and not z_up:
        return Hint("at rest the accelerometer reads -1 g on z: the sensor's z axis points down, "
                    "so in ENU roll sits at +-180 deg", "if the sensor is z-down",
                    Fix("frame", "ned", "pass"))
    return None


def find_gaps(t: np.ndarray, factor: float = GAP_FACTOR) -> dict:
    """Steps longer than `factor` x the median step: count, size and where."""
    st = _Steps()
    if factor != GAP_FACTOR:
        st.guess = factor * float(np.median(np.diff(t))) if len(t) > 1 else None
    st.add(np.diff(np.asarray(t, float)), 0)
    return st.gaps(factor)


def summary(rec: Recording) -> str:
    """One line describing what was read: for the CLI to print to stderr."""
    span = float(rec.t[-1] - rec.t[0]) if len(rec) else 0.0
    return summary_line(rec.meta, len(rec), span, rec.rate, rec.q_ref is not None, rec.frame)


def summary_line(m: dict, n: int, span: float, rate: float, has_q: bool, frame: str) -> str:
    """summary() from the numbers (a streamed log has no Recording)."""
    parts = [f"{m.get('source', '?')}: {n} samples, {span:.2f} s at {rate:.4g} Hz"]
    if m.get("format"):
        parts.append(m["format"])
    if m.get("units"):
        u = m["units"]
        parts.append("units " + " ".join(f"{k}={v}" for k, v in u.items()))
    nr = m.get("nan_rows", {})
    if nr.get("any"):
        parts.append(f"{nr['any']} row(s) with NaN kept")
    if m.get("duplicate_times"):
        parts.append(f"{m['duplicate_times']} duplicate timestamp(s)")
    g = m.get("gaps", {})
    if g.get("count"):
        parts.append(f"{g['count']} gap(s) > {g['threshold_s'] * 1e3:.3g} ms (longest "
                     f"{g['max_dt_s'] * 1e3:.4g} ms)")
    if has_q:
        parts.append(f"reference quaternion ({frame})")
    for w in m.get("warnings", []):
        parts.append(w)
    return "; ".join(parts)
