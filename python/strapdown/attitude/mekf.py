"""`mekf`: the multiplicative (error-state) EKF of src/sd_mekf.c, registered in
the filter registry on import. Model, equations and parameters: docs/filters.md."""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .core import arr
from .filters import continuing, register

# keys of the registry's other filters beyond their C parameter sets (one params dict
# may serve several filters in strapdown.attitude.run): ignored here, not an error
# keys of the other filters (one parameter set can be given to every filter:
# strapdown.estimate checks the names against all of them)
_OTHER_FILTERS_KEYS = {"q0", "meas_var", "p0", "p0_bias", "gap_noise"}


def default_params(precision: str = "float64") -> dict:
    from .core import core
    return dict(core(precision).mekf_default_params())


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


def check_params(params: dict, defaults: dict, foreign=()) -> dict:
    """mekf's overrides from params: None keeps the default, keys of the other
    filters (foreign) are ignored, any other unknown name is an InputError
    listing the valid ones."""
    unknown = sorted(k for k in params if k not in defaults and k not in foreign
                     and k not in _OTHER_FILTERS_KEYS)
    if unknown:
        raise InputError(f"mekf: unknown parameter(s) {', '.join(unknown)}; valid: "
                         f"{', '.join(sorted(defaults))}")
    return {k: _scalar(k, v) for k, v in params.items() if k in defaults and v is not None}


def _foreign_keys(c) -> set:
    keys = set()
    for name in ("ekf_default_params", "ekf_rw_default_params"):
        if hasattr(c, name):
            keys |= set(getattr(c, name)())
    return keys


def _mekf(c, inp, params, state=None):
    defaults = c.mekf_default_params()
    p = check_params(params, defaults, _foreign_keys(c))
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
        if state is None:
            q, bias, flags = c.mekf(*args)
        else:
            go = continuing(state)
            q, bias, flags, state["blob"] = c.mekf(*args, dt0=state["dt0"] if go else 0.0,
                                                   state=state["blob"] if go else None,
                                                   return_state=True)
    except ValueError as e:  # out-of-range value: one line, no traceback
        raise InputError(f"{e} (given: {p})") from None
    merged = dict(defaults)
    merged.update(p)
    return {"q": q, "flags": flags, "bias": bias, "params": merged}


register("mekf", _mekf, "multiplicative EKF: nav-frame attitude error + gyro bias, decoupled "
         "tilt/heading updates, rest and magnetic-disturbance handling, 6D without a "
         "magnetometer (recommended)")
