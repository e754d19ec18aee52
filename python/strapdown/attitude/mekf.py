"""`mekf`: the multiplicative (error-state) EKF of src/sd_mekf.c, registered in
the filter registry on import. Model, equations and parameters: docs/filters.md."""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .core import arr
from .filters import batch_call, register

def _scalar(name, v) -> float:
    """The filter's noise model is isotropic: a per-axis value (e.g. gyr_noise or
    bias_rw from the Allan analysis, strapdown.analysis.noise.filter_params) is
    turned into its root mean square over the axes."""
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"mekf: parameter {name} must be a number, got {v!r}") from None
    if a.size == 0:
        raise InputError(f"mekf: parameter {name} is empty")
    return float(a[0]) if a.size == 1 else float(np.sqrt(np.mean(a * a)))


def overrides(params: dict, defaults: dict) -> dict:
    """mekf's values from params (names already checked by attitude.run): None keeps the
    default, another filter's key (one set may serve every filter) is not mekf's."""
    return {k: _scalar(k, v) for k, v in params.items() if k in defaults and v is not None}


def _mekf(c, inp, params, state=None):
    defaults = c.mekf_default_params()
    p = overrides(params, defaults)
    up = 1 if float(np.asarray(inp.acc_ref)[2]) > 0 else -1
    n = len(inp.t)
    mag = inp.mag
    if mag is None:  # 6D: no magnetometer (the same as an all-NaN one)
        mag = np.full((n, 3), np.nan)
    mag = arr(mag, inp.precision)
    mag_ref = np.asarray(inp.mag_ref, float) if inp.mag_ref is not None else np.full(3, np.nan)
    if not (np.isfinite(mag_ref[:2]).all() and np.hypot(mag_ref[0], mag_ref[1]) > 0):
        # no field to define north (6D): any horizontal reference; heading then starts at 0
        mag_ref = np.array([1.0, 0.0, 0.0])
    args = (inp.t, inp.gyr, inp.acc, mag, arr(mag_ref, inp.precision), up, p)
    try:
        q, bias, flags = batch_call(c.mekf, args, state)
    except ValueError as e:  # out-of-range value: one line, no traceback
        raise InputError(f"{e} (given: {p})") from None
    merged = dict(defaults)
    merged.update(p)
    return {"q": q, "flags": flags, "bias": bias, "params": merged}


register("mekf", _mekf, "multiplicative EKF: nav-frame attitude error + gyro bias, decoupled "
         "tilt/heading updates, rest and magnetic-disturbance handling, 6D without a "
         "magnetometer (recommended)")
