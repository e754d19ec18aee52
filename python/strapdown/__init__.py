"""Strapdown: attitude estimation and noise characterisation for low-cost IMUs.

Pipeline: sensors (simulation) -> calibration (field, magnetometer) ->
attitude (TRIAD, gyro, EKFs, mekf; one C core) -> analysis (Allan variance,
evaluation) -> I/O and the `strapdown` command line.
"""
from .errors import InputError

__version__ = "0.1.0"

# The public names are imported on first use: `import strapdown` (and so the
# command line's start-up, which an early Ctrl-C must be able to interrupt
# cleanly) stays light.
_LAZY = {
    "FILTERS": (".attitude", "FILTERS"),
    "estimate": (".attitude", "estimate"),
    "Recording": (".recording", "Recording"),
    "allan_deviation": (".analysis.allan", "allan_deviation"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(mod, __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'strapdown' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = ["FILTERS", "InputError", "Recording", "allan_deviation", "estimate"]
