"""The registry of attitude filters: each entry a thin wrapper calling one batch
entry point of the C core. Adding a filter = one function + one entry."""
from __future__ import annotations

from typing import Callable

import numpy as np

from .core import arr

TRIAD_METHODS = {"balanced": 0, "gravity_first": 1}


def _triad(c, inp, params):
    q, flags = c.triad(inp.acc, inp.mag, inp.acc_ref, inp.mag_ref, inp.method)
    return {"q": q, "flags": flags}


def _gyro(c, inp, params):
    q0 = params.get("q0")  # None: start from the first TRIAD; "zero": identity (paper Fig. 3)
    if isinstance(q0, str) and q0 == "zero":
        q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q0 = None if q0 is None else arr(q0, inp.precision)
    q, flags = c.gyro(inp.t, inp.gyr, inp.acc, inp.mag, inp.acc_ref, inp.mag_ref, inp.method, q0)
    return {"q": q, "flags": flags}


def _merged(defaults: dict, params: dict) -> dict:
    out = dict(defaults)
    out.update({k: v for k, v in params.items() if k in defaults and v is not None})
    return out


def _ekf(c, inp, params):
    p = _merged(c.ekf_default_params(), params)
    q, flags = c.ekf(inp.t, inp.gyr, inp.acc, inp.mag, inp.acc_ref, inp.mag_ref, inp.method,
                     arr(p["gyr_noise"], inp.precision), arr(p["meas_var"], inp.precision),
                     float(p["p0"]))
    return {"q": q, "flags": flags, "params": p}


def _ekf_rw(c, inp, params):
    p = _merged(c.ekf_rw_default_params(), params)
    q, bias, flags = c.ekf_rw(inp.t, inp.gyr, inp.acc, inp.mag, inp.acc_ref, inp.mag_ref,
                              inp.method, arr(p["gyr_noise"], inp.precision),
                              arr(p["bias_rw"], inp.precision), arr(p["meas_var"], inp.precision),
                              float(p["p0"]), float(p["p0_bias"]))
    return {"q": q, "flags": flags, "bias": bias, "params": p}


# name -> (runner, one-line description); order is the order of output columns
FILTERS: dict[str, tuple[Callable, str]] = {
    "triad": (_triad, "TRIAD alone (paper eq. 4, balanced TRIAD3 by default)"),
    "gyro": (_gyro, "gyro kinematics alone (paper eq. 1) from the first TRIAD"),
    "ekf": (_ekf, "the paper's standard EKF: quaternion state, TRIAD measurement"),
    "ekf_rw": (_ekf_rw, "the paper's augmented EKF: quaternion + gyro random-walk bias"),
}


def register(name: str, runner: Callable, description: str) -> None:
    FILTERS[name] = (runner, description)
