"""Strapdown: attitude estimation and noise characterisation for low-cost IMUs.

Pipeline: sensors (simulation) -> calibration (field, magnetometer) ->
attitude (TRIAD, gyro, EKFs; one C core) -> analysis (Allan variance,
evaluation) -> I/O and the `strapdown` command line.
"""
from .attitude import FILTERS, estimate
from .errors import InputError
from .recording import Recording

__version__ = "0.1.0"


def __getattr__(name):
    # lazily exposed so importing strapdown stays light
    if name == "allan_deviation":
        from .analysis.allan import allan_deviation
        return allan_deviation
    raise AttributeError(name)


__all__ = ["FILTERS", "InputError", "Recording", "allan_deviation", "estimate"]
