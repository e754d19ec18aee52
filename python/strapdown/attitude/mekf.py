"""`mekf`: the multiplicative (error-state) EKF of src/sd_mekf.c, registered in
the filter registry on import. Model, equations and parameters: docs/filters.md."""
from __future__ import annotations

import numpy as np

from .core import arr
from .filters import register


def default_params(precision: str = "float64") -> dict:
    from .core import core
    return dict(core(precision).mekf_default_params())


def _mekf(c, inp, params):
    defaults = c.mekf_default_params()
    # like the other wrappers: keys of other filters are ignored, None keeps the default
    p = {k: float(v) for k, v in params.items() if k in defaults and v is not None}
    up = 1 if float(np.asarray(inp.acc_ref)[2]) > 0 else -1
    q, bias, flags = c.mekf(inp.t, inp.gyr, inp.acc, inp.mag, arr(inp.mag_ref, inp.precision), up, p)
    merged = dict(defaults)
    merged.update(p)
    return {"q": q, "flags": flags, "bias": bias, "params": merged}


register("mekf", _mekf, "multiplicative EKF: nav-frame attitude error + gyro bias, decoupled "
         "tilt/heading updates, rest and magnetic-disturbance handling (recommended)")
