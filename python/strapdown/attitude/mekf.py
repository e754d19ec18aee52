"""`mekf`: the multiplicative (error-state) EKF of src/sd_mekf.c, registered in
the filter registry on import. Model, equations and parameters: docs/filters.md."""
from __future__ import annotations

import numpy as np

from .core import arr
from .filters import register


def default_params(precision: str = "float64") -> dict:
    from .core import core
    return dict(core(precision).mekf_default_params())


def _scalar(v) -> float:
    """The filter's noise model is isotropic: a per-axis value (e.g. gyr_noise or
    bias_rw from the Allan analysis, strapdown.analysis.noise.filter_params) is
    turned into its root mean square over the axes."""
    a = np.asarray(v, dtype=float).ravel()
    if a.size == 0:
        raise ValueError("mekf: empty parameter value")
    return float(a[0]) if a.size == 1 else float(np.sqrt(np.mean(a * a)))


def _mekf(c, inp, params):
    defaults = c.mekf_default_params()
    # like the other wrappers: keys of other filters are ignored, None keeps the default
    p = {k: _scalar(v) for k, v in params.items() if k in defaults and v is not None}
    up = 1 if float(np.asarray(inp.acc_ref)[2]) > 0 else -1
    q, bias, flags = c.mekf(inp.t, inp.gyr, inp.acc, inp.mag, arr(inp.mag_ref, inp.precision), up, p)
    merged = dict(defaults)
    merged.update(p)
    return {"q": q, "flags": flags, "bias": bias, "params": merged}


register("mekf", _mekf, "multiplicative EKF: nav-frame attitude error + gyro bias, decoupled "
         "tilt/heading updates, rest and magnetic-disturbance handling (recommended)")
