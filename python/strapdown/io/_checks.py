"""Validation shared by every reader: one place decides what is bad input."""
from __future__ import annotations

import warnings as pywarnings

import numpy as np

from ..errors import Fix, Hint, InputError
from ..recording import Recording

GAP_FACTOR = 1.5  # a step longer than this times the median step is a gap


def _rows(idx: np.ndarray, limit: int = 5) -> str:
    # 1-based data rows, as a user counts them (header excluded)
    shown = ", ".join(str(int(i) + 1) for i in idx[:limit])
    return shown + (", ..." if len(idx) > limit else "")


def finish(t, gyr, acc, mag, *, source: str, q_ref=None, movement=None, frame="ned",
           meta: dict | None = None, mag_optional: bool = False) -> Recording:
    """Checks the arrays and builds the Recording. Raises InputError on bad input.

    Policy: NaN in t is rejected; NaN sensor rows are kept (the filters predict
    through them) and counted in meta["nan_rows"]; a file without one finite
    sensor row is rejected; time must not go backwards; gaps are reported.
    """
    meta = dict(meta or {})
    meta.setdefault("source", source)
    t = np.ascontiguousarray(t, dtype=float).reshape(-1)
    n = len(t)
    if n == 0:
        raise InputError(f"{source}: no data rows")
    arrays = {"gyr": gyr, "acc": acc, "mag": mag}
    for k, a in arrays.items():
        a = np.ascontiguousarray(a, dtype=float)
        if a.shape != (n, 3):
            raise InputError(f"{source}: {k} has shape {a.shape}, expected ({n}, 3)")
        if np.isinf(a).any():
            a = np.where(np.isinf(a), np.nan, a)  # an overflowed reading is a missing one
        arrays[k] = a
    bad_t = np.flatnonzero(~np.isfinite(t))
    if len(bad_t):
        raise InputError(f"{source}: {len(bad_t)} row(s) with no valid time (rows {_rows(bad_t)})")
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if len(back):
        i = back[0]
        raise InputError(f"{source}: time goes backwards at row {i + 2} ({t[i]:.6g} s -> "
                         f"{t[i + 1]:.6g} s; {len(back)} such step(s))")
    if n > 1 and t[-1] == t[0]:
        raise InputError(f"{source}: time does not advance (all {n} rows at t = {t[0]:.6g} s)")
    nan_any = np.zeros(n, bool)
    nan_rows = {}
    for k, a in arrays.items():
        m = ~np.isfinite(a).all(axis=1)
        nan_rows[k] = int(m.sum())
        nan_any |= m
    ga_ok = np.isfinite(arrays["gyr"]).all(axis=1) & np.isfinite(arrays["acc"]).all(axis=1)
    if not ga_ok.any() or (nan_any.all() and not mag_optional):
        raise InputError(f"{source}: no row with finite gyroscope, accelerometer"
                         f"{'' if mag_optional else ' and magnetometer'} values ({n} rows)")
    meta["nan_rows"] = {**nan_rows, "any": int(nan_any.sum())}
    if nan_any.any():
        meta["nan_row_index"] = np.flatnonzero(nan_any)[:20].tolist()
    meta["gaps"] = find_gaps(t)
    meta["duplicate_times"] = int((dt == 0).sum())
    warnings = meta.setdefault("warnings", [])
    med = float(np.median(dt)) if len(dt) else 0.0
    if n > 50 and med >= 0.5:
        # IMUs sample at 10 Hz and more: a step of seconds is time in ms read as s
        warnings.append(Hint(f"median time step is {med:.4g} s ({1 / med:.3g} Hz)",
                             "if time is in ms", Fix("t_unit", "ms", "pass")))
    # (time in ms also makes the gyro look wrong: that hint waits for the time's)
    hint = None if n > 50 and med >= 0.5 else gyro_unit_hint(
        t, arrays["gyr"], arrays["acc"], arrays["mag"], unit=meta.get("units", {}).get("gyr", "rad/s"))
    if hint:
        warnings.append(hint)
    if q_ref is not None:
        q_ref = np.ascontiguousarray(q_ref, dtype=float)
        if q_ref.shape != (n, 4):
            raise InputError(f"{source}: reference quaternion has shape {q_ref.shape}, expected ({n}, 4)")
    if movement is not None:
        movement = np.asarray(movement).reshape(-1).astype(bool)
        if movement.shape != (n,):
            raise InputError(f"{source}: movement mask has {movement.size} entries, expected {n}")
    return Recording(t, arrays["gyr"], arrays["acc"], arrays["mag"], q_ref, movement, frame, meta)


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
    with np.errstate(all="ignore"):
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
    dt = np.diff(t)
    if len(dt) == 0:
        return {"count": 0, "threshold_s": None, "max_dt_s": None, "missing_s": 0.0, "rows": []}
    med = float(np.median(dt))
    thr = factor * med
    idx = np.flatnonzero(dt > thr) if med > 0 else np.flatnonzero(dt > 0)
    return {
        "count": int(len(idx)),
        "threshold_s": thr,
        "median_dt_s": med,
        "max_dt_s": float(dt.max()),
        "missing_s": float((dt[idx] - med).sum()) if len(idx) else 0.0,
        "rows": [int(i) + 2 for i in idx[:20]],  # 1-based data row after the gap
    }


def summary(rec: Recording) -> str:
    """One line describing what was read: for the CLI to print to stderr."""
    m = rec.meta
    parts = [f"{m.get('source', '?')}: {len(rec)} samples, {rec.t[-1] - rec.t[0]:.2f} s at "
             f"{rec.rate:.4g} Hz"]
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
    if rec.q_ref is not None:
        parts.append(f"reference quaternion ({rec.frame})")
    for w in m.get("warnings", []):
        parts.append(w)
    return "; ".join(parts)
