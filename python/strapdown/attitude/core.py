"""Access to the compiled C core in either precision."""
from __future__ import annotations

import numpy as np

from ..errors import InputError

PRECISIONS = ("float64", "float32")


def core(precision: str = "float64"):
    """The extension module for `precision`: the same C source built twice."""
    if precision == "float64":
        from .. import _core64 as c
    elif precision == "float32":
        from .. import _core32 as c
    else:
        raise InputError(f"unknown precision {precision!r} (use float32 or float64)")
    return c


def dtype(precision: str):
    return np.float32 if precision == "float32" else np.float64


def arr(x, precision: str, cols: int | None = None) -> np.ndarray:
    """C-contiguous array of the core's scalar type (what the binding takes)."""
    a = np.ascontiguousarray(np.asarray(x, dtype=np.float64), dtype=dtype(precision))
    if cols is not None and (a.ndim != 2 or a.shape[1] != cols):
        raise InputError(f"expected an (N, {cols}) array, got shape {a.shape}")
    return a
