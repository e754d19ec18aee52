"""`strapdown.estimate`: run the C filters on whole arrays."""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from . import core as _core
from .filters import FILTERS, TRIAD_METHODS, check_param_names
from .reference import acc_ref as _acc_ref
from .reference import check_frame, mag_ref_from_rest, ned_to_frame


@dataclass
class Inputs:
    """Arrays as the binding takes them (C-contiguous, core dtype)."""
    t: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray               # all NaN when there is no magnetometer
    acc_ref: np.ndarray
    mag_ref: np.ndarray           # a placeholder (north) when there is none
    method: int
    precision: str
    has_mag: bool = True          # False: 6D, heading from the gyro only


@dataclass
class Result:
    """One filter's output: q, flags and (`bias`, `params`) what else it returns."""
    name: str
    q: np.ndarray                 # (N, 4) float64, NaN where no estimate yet
    flags: np.ndarray             # (N,) uint8 SD_FLAG_* bits (strapdown.attitude.FLAGS)
    extra: dict = field(default_factory=dict)

    @property
    def bias(self) -> np.ndarray | None:
        """(N, 3) estimated gyro bias, rad/s (body frame); None: no bias state."""
        b = self.extra.get("bias")
        return None if b is None else np.asarray(b, np.float64)

    @property
    def params(self) -> dict:
        """The parameters the filter ran with (defaults merged with the overrides)."""
        return dict(self.extra.get("params", {}))

    def flag(self, name: str) -> np.ndarray:
        """(N,) bool: the samples with flag `name` (e.g. "no_mag", "rest"; FLAGS)."""
        try:
            bit = FLAGS[name.lower()]
        except KeyError:
            raise InputError(f"unknown flag {name!r} (use {', '.join(FLAGS)})") from None
        return (np.asarray(self.flags) & bit) != 0

    @property
    def euler_deg(self) -> np.ndarray:
        """(N, 3) ZYX roll, pitch, yaw in degrees (computed by the C core)."""
        from ..quat import euler_deg
        return euler_deg(self.q)


# SD_FLAG_* of src/sd_status.h, by name
FLAGS = {"no_meas": 0x01, "not_init": 0x02, "bad_gyro": 0x04, "bad_dt": 0x08, "rejected": 0x10,
         "no_mag": 0x20, "rest": 0x40, "mag_dist": 0x80}

# the reference field when there is no magnetometer: any horizontal one (the
# filters then use gravity alone; heading starts at yaw 0)
_NO_MAG_REF = np.array([1.0, 0.0, 0.0])


def _validate(gyr, acc, mag, rate, t):
    gyr, acc = (np.asarray(a, float) for a in (gyr, acc))
    if mag is None:
        mag = np.full(np.shape(gyr), np.nan)
    mag = np.asarray(mag, float)
    for name, a in (("gyr", gyr), ("acc", acc), ("mag", mag)):
        if a.ndim != 2 or a.shape[1] != 3:
            raise InputError(f"{name} must be an (N, 3) array, got shape {a.shape}")
    n = len(gyr)
    if n == 0:
        raise InputError("no samples")
    if len(acc) != n or len(mag) != n:
        raise InputError(f"gyr, acc and mag lengths differ ({n}, {len(acc)}, {len(mag)})")
    if t is None:
        if rate is None or not np.isfinite(rate) or rate <= 0:
            raise InputError(f"rate must be a positive number of Hz, got {rate!r}")
        t = np.arange(n) / float(rate)
    else:
        if rate is not None:
            raise InputError("give t or rate, not both (rate is for samples without time stamps)")
        t = np.asarray(t, float).reshape(-1)
        if len(t) != n:
            raise InputError(f"t has {len(t)} samples, sensors have {n}")
        if not np.all(np.isfinite(t)):
            raise InputError("time column contains NaN or infinite values")
        if np.any(np.diff(t) < 0):
            k = int(np.argmax(np.diff(t) < 0)) + 1
            raise InputError(f"time goes backwards at sample {k}")
    return gyr, acc, mag, t


def prepare(gyr, acc, mag, rate=None, t=None, frame="ned", mag_ref=None, precision="float64",
            triad="balanced", has_mag: bool | None = None) -> tuple[Inputs, dict]:
    """Checks and converts the inputs once for `run` (mag None or all NaN: 6D).
    Returns (inputs, info); info says the frame, the reference field and, in 6D,
    heading = "gyro only". has_mag: whether the whole log has a finite magnetometer
    row, when these are its first rows only (None: from these)."""
    frame = check_frame(frame)
    gyr, acc, mag, t = _validate(gyr, acc, mag, rate, t)
    info: dict = {"frame": frame}
    if has_mag is None:
        has_mag = bool(np.isfinite(mag).all(axis=1).any())
    if not has_mag:
        # 6D: tilt from gravity, heading from the gyro alone (from yaw 0)
        info["heading"] = "gyro only"
        if mag_ref is None:
            mag_ref = _NO_MAG_REF
    elif mag_ref is None:
        mag_ref, rest = mag_ref_from_rest(t, acc, mag)
        info["mag_ref_from_data"] = rest
    mag_ref = np.asarray(mag_ref, float).reshape(-1)
    if mag_ref.shape != (3,) or not np.all(np.isfinite(mag_ref)) or np.linalg.norm(mag_ref) == 0:
        raise InputError("mag_ref must be three finite numbers N E D, not all zero")
    info["mag_ref_ned"] = mag_ref.tolist()
    if triad not in TRIAD_METHODS:
        raise InputError(f"unknown TRIAD method {triad!r} (use {', '.join(TRIAD_METHODS)})")
    p = precision
    _core.core(p)  # validates precision
    base = Inputs(None, None, None, None, _core.arr(_acc_ref(frame), p),
                  _core.arr(ned_to_frame(mag_ref, frame), p), TRIAD_METHODS[triad], p, has_mag)
    return inputs_like(base, t[0], t, gyr, acc, mag), info


def inputs_like(base: Inputs, t0: float, t, gyr, acc, mag) -> Inputs:
    """Inputs for more samples of the log `base` was prepared from (a later chunk):
    its references, precision and method; time relative to the log's first sample
    t0 (float32 cannot hold absolute timestamps)."""
    gyr, acc, mag, t = _validate(gyr, acc, mag, None, t)
    p = base.precision
    return Inputs(_core.arr(t - t0, p), _core.arr(gyr, p), _core.arr(acc, p), _core.arr(mag, p),
                  base.acc_ref, base.mag_ref, base.method, p, base.has_mag)


def run(inp: Inputs, filters=None, params: dict | None = None, states: dict | None = None,
        dt0=None) -> dict[str, Result]:
    """Runs each named filter on prepared inputs; params maps filter -> overrides
    (or is one dict applied to all). states (a log in chunks, attitude.stream):
    filter -> the dict it keeps between chunks; dt0 the step into this chunk from
    the previous one's last sample (None: the first chunk)."""
    names = list(FILTERS) if not filters else list(filters)
    params = params or {}
    per_filter = any(k in FILTERS for k in params)
    c = _core.core(inp.precision)
    out = {}
    for name in names:
        if name not in FILTERS:
            raise InputError(f"unknown filter {name!r} (available: {', '.join(FILTERS)})")
        per = params.get(name, {}) if per_filter else params
        check_param_names(c, name, per)  # the one name check, for every runner
        kw = {}
        if states is not None:
            if "state" not in inspect.signature(FILTERS[name][0]).parameters:
                raise InputError(f"filter {name!r} cannot run on a log in chunks (its runner "
                                 "takes no state)")
            kw["state"] = st = states.setdefault(name, {})
            st["dt0"] = dt0
        try:
            r = FILTERS[name][0](c, inp, dict(per), **kw)
        except ValueError as e:  # the binding rejects bad references/shapes
            raise InputError(str(e)) from None
        extra = {k: v for k, v in r.items() if k not in ("q", "flags")}
        out[name] = Result(name, np.asarray(r["q"], np.float64), np.asarray(r["flags"]), extra)
    return out


def estimate(gyr, acc, mag=None, rate=None, filter="mekf", frame="ned", mag_ref=None,
             precision="float64", t=None, triad="balanced", return_state=False, **params):
    """(N, 4) quaternions [w, x, y, z], body -> navigation frame.

    gyr rad/s, acc m/s^2 (specific force), mag any unit (only its direction is
    used); rate in Hz (or t, per-sample times in s, for non-uniform steps).
    mag None or all NaN: 6D, the tilt from gravity and the heading from the gyro
    alone (starting at yaw 0; the flag "no_mag" is set). filter: a name of
    FILTERS, by default the recommended "mekf"; "ekf" and "ekf_rw" are the
    paper's two. mag_ref: reference field as north, east, down (any unit); None
    takes the dip from the first second, assumed at rest (heading then from
    magnetic north). Extra keyword arguments set the filter's parameters (e.g.
    meas_var); a name no filter knows is an error listing the valid ones (one of
    another filter is ignored: one Allan-derived set serves every filter).
    return_state: return the Result instead (q, flags, bias where the filter
    has a gyro-bias state, else None, and params).
    """
    if filter not in FILTERS:
        raise InputError(f"unknown filter {filter!r} (available: {', '.join(FILTERS)})")
    # names first: a misspelled keyword costs no input checks
    check_param_names(_core.core(precision if precision in _core.PRECISIONS else "float64"),
                      filter, params)
    inp, _ = prepare(gyr, acc, mag, rate, t, frame, mag_ref, precision, triad)
    r = run(inp, [filter], {filter: params})[filter]
    return r if return_state else r.q
