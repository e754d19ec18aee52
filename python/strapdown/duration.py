"""Durations as people write them: 60, 90s, 30min, 4h, 1h30min, 2.5d -> seconds.
One grammar for every command and function that takes a time span."""
from __future__ import annotations

import math
import re

from .errors import InputError

_UNITS = {"": 1.0, "s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
          "ms": 1e-3, "m": 60.0, "min": 60.0, "mins": 60.0, "minute": 60.0, "minutes": 60.0,
          "h": 3600.0, "hr": 3600.0, "hrs": 3600.0, "hour": 3600.0, "hours": 3600.0,
          "d": 86400.0, "day": 86400.0, "days": 86400.0}
_PART = re.compile(r"\s*((?:\d+(?:\.\d*)?|\.\d+)(?:e[-+]?\d+)?)\s*([a-z]*)\s*")


def parse_duration(text, what: str = "duration") -> float:
    """'4h', '90s', '30min', '1h30min', '2.5', 45 -> seconds (> 0). `what` names
    the quantity in errors (e.g. "max_tau")."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
    else:
        s = str(text).strip().lower()
        value, pos = 0.0, 0
        if not s:
            raise InputError(f"{what} is empty (use e.g. 60, 90s, 30min, 4h)")
        while pos < len(s):
            m = _PART.match(s, pos)
            bare_inside = m is not None and not m.group(2) and m.end() < len(s)  # "1.2.3s"
            if not m or m.end() == pos or m.group(2) not in _UNITS or bare_inside:
                raise InputError(f"cannot parse {what} {text!r} (use e.g. 60, 90s, 30min, 4h)")
            value += float(m.group(1)) * _UNITS[m.group(2)]
            pos = m.end()
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"{what} must be a positive time, got {text!r}")
    return value
