"""The registry of attitude filters: each entry a thin wrapper calling one batch
entry point of the C core. Adding a filter = one function + one entry.

A runner is called as runner(core, inputs, params, state=None) and returns a
dict with q, flags and, where the filter has them, bias and params. state (a
log in chunks, strapdown.attitude.stream): a dict kept between the calls of one
log; its "dt0" is None on the first chunk, else the step from the previous
chunk's last sample (core precision); the runner keeps there what the next
call needs (the C filter's state as bytes, or the last estimate). inputs.mag is an (N, 3)
array (all NaN when there is no magnetometer: inputs.has_mag is then False) so
that every runner can pass it on; the ones here pass None to the core then.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..errors import InputError
from .core import arr

TRIAD_METHODS = {"balanced": 0, "gravity_first": 1}


def _mag(inp):
    return inp.mag if inp.has_mag else None


def _keep_last(state, q) -> None:
    # the last estimate, for the next chunk (none before the first one)
    if state is not None and len(q) and np.isfinite(q[-1, 0]):
        state["last"] = np.array(q[-1])


def continuing(state) -> bool:
    return state is not None and state.get("dt0") is not None


def batch_call(fn, args, state):
    """(q, bias, flags) of a C batch entry point that carries its filter state between the
    chunks of a log: state None runs the whole log in one call; else the filter continues
    from the previous chunk's state bytes (kept in state["blob"]) when there is one."""
    if state is None:
        return fn(*args)
    go = continuing(state)
    q, bias, flags, state["blob"] = fn(*args, dt0=state["dt0"] if go else 0.0,
                                       state=state["blob"] if go else None, return_state=True)
    return q, bias, flags


def _triad(c, inp, params, state=None):
    last0 = state.get("last") if continuing(state) else None
    q, flags = c.triad(inp.acc, _mag(inp), inp.acc_ref, inp.mag_ref, inp.method, last0)
    _keep_last(state, q)
    return {"q": q, "flags": flags}


def _gyro(c, inp, params, state=None):
    if continuing(state):
        # from the previous chunk's last estimate; a zero step into the chunk is one
        # (flagged bad_dt) as inside one call
        q0, dt0 = state.get("last"), state["dt0"] or c.BATCH_BAD_DT0
    else:
        q0, dt0 = params.get("q0"), 0.0  # None: from the first TRIAD; "zero": identity (Fig. 3)
        if isinstance(q0, str) and q0 == "zero":
            q0 = np.array([1.0, 0.0, 0.0, 0.0])
        q0 = None if q0 is None else arr(q0, inp.precision)
    q, flags = c.gyro(inp.t, inp.gyr, inp.acc, _mag(inp), inp.acc_ref, inp.mag_ref, inp.method,
                      q0, dt0)
    _keep_last(state, q)
    return {"q": q, "flags": flags}


# the paper's two EKFs: one C implementation; ekf has no bias states
KF_SIZES = {"ekf": 4, "ekf_rw": 7}
_KF_ONLY_RW = ("bias_rw", "p0_bias")
# (length, smallest allowed, whether the smallest itself is allowed)
_KF_RANGES = {"gyr_noise": (3, 0.0, True), "bias_rw": (3, 0.0, True), "meas_var": (4, 0.0, False),
              "p0": (1, 0.0, False), "p0_bias": (1, 0.0, False), "gap_noise": (1, 0.0, True)}


def kf_default_params(c, name: str) -> dict:
    """The defaults of ekf or ekf_rw (the C core's, by name)."""
    d = dict(c.kf_default_params())
    if name == "ekf":
        for k in _KF_ONLY_RW:
            d.pop(k)
    return d


def _check_kf(name: str, p: dict) -> None:
    """One-line errors for values the C init would refuse (SD_ERR_ARG)."""
    for k, v in p.items():
        size, lo, closed = _KF_RANGES[k]
        a = np.asarray(v, dtype=float).reshape(-1)
        if a.size != size:
            raise InputError(f"{name}: {k} needs {size} value(s), got {a.size}")
        inf_ok = k == "meas_var"  # inf: that component ignored
        bad = np.isnan(a) | (a < lo if closed else a <= lo) | (np.isinf(a) & ~inf_ok)
        if bad.any():
            rel = ">= 0" if closed else "> 0"
            raise InputError(f"{name}: {k} must be finite and {rel}"
                             f"{' (inf ignores a component)' if inf_ok else ''}, got {v!r}")


def _merged(defaults: dict, params: dict) -> dict:
    out = dict(defaults)
    out.update({k: v for k, v in params.items() if k in defaults and v is not None})
    return out


def _kf(name: str) -> Callable:
    n_x = KF_SIZES[name]

    def run(c, inp, params, state=None):
        p = _merged(kf_default_params(c, name), params)
        _check_kf(name, p)
        full = _merged(dict(c.kf_default_params()), p)
        v = lambda k: arr(full[k], inp.precision).reshape(-1)  # noqa: E731
        args = (n_x, inp.t, inp.gyr, inp.acc, _mag(inp), inp.acc_ref, inp.mag_ref, inp.method,
                v("gyr_noise"), v("bias_rw"), v("meas_var"), float(full["p0"]),
                float(full["p0_bias"]), float(full["gap_noise"]))
        q, bias, flags = batch_call(c.kf, args, state)
        out = {"q": q, "flags": flags, "params": p}
        if bias is not None:
            out["bias"] = bias
        return out
    return run


# name -> (runner, one-line description); order is the order of output columns
FILTERS: dict[str, tuple[Callable, str]] = {
    "triad": (_triad, "TRIAD alone (paper eq. 4, balanced TRIAD3 by default)"),
    "gyro": (_gyro, "gyro kinematics alone (paper eq. 1) from the first TRIAD"),
    "ekf": (_kf("ekf"), "the paper's standard EKF: quaternion state, TRIAD measurement"),
    "ekf_rw": (_kf("ekf_rw"), "the paper's augmented EKF: quaternion + gyro random-walk bias"),
}

# name -> the parameter names a filter accepts (core -> names); filters
# registered without one are looked up as core.<name>_default_params()
_PARAM_NAMES: dict[str, Callable] = {
    "triad": lambda c: (),
    "gyro": lambda c: ("q0",),
    "ekf": lambda c: tuple(kf_default_params(c, "ekf")),
    "ekf_rw": lambda c: tuple(kf_default_params(c, "ekf_rw")),
}


def param_names(c, name: str) -> tuple | None:
    """The parameter names `name` accepts, or None when unknown."""
    if name in _PARAM_NAMES:
        return tuple(_PARAM_NAMES[name](c))
    d = getattr(c, f"{name}_default_params", None)
    return tuple(d()) if d else None


def check_param_names(c, name: str, params: dict) -> None:
    """A parameter no filter knows (e.g. misspelled) is an error listing the valid
    ones of `name`. One of another filter is ignored, so that one set (e.g. the
    Allan analysis' filter_params: gyr_noise, bias_rw, meas_var) serves them all."""
    valid = param_names(c, name)
    if valid is None:
        return
    known = set(valid)
    for other in FILTERS:
        known.update(param_names(c, other) or ())
    bad = sorted(k for k in params if k not in known)
    if bad:
        listing = ", ".join(valid) if valid else "none"
        raise InputError(f"{name}: unknown parameter{'s' * (len(bad) > 1)} {', '.join(bad)} "
                         f"(valid: {listing})")


def register(name: str, runner: Callable, description: str,
             params: Callable | None = None) -> None:
    """Adds a filter; params(core) -> its parameter names (for the name check)."""
    FILTERS[name] = (runner, description)
    if params is not None:
        _PARAM_NAMES[name] = params
