"""Attitude estimation: thin Python wrappers over the C core (src/).

Each filter in `FILTERS` calls one batch entry point of the compiled core;
no estimator is written in Python."""
from .estimate import FLAGS, Result, estimate, prepare, run
from .filters import FILTERS, register
from . import mekf  # noqa: F401,E402  (registers the recommended filter)

__all__ = ["FILTERS", "FLAGS", "Result", "estimate", "prepare", "register", "run"]
