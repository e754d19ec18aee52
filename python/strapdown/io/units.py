"""Unit names accepted in CSV headers and on the command line, as factors to SI.

Internal units are fixed (docs/conventions.md): s, rad/s, m/s^2, uT.
"""
from __future__ import annotations

import math

from ..errors import InputError
from ..constants import G0  # noqa: F401  (units.G0: the "g" of accelerometer datasheets)


# canonical spelling -> factor to the internal unit; aliases map onto canonical spellings
GYR_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180.0}
ACC_UNITS = {"m/s2": 1.0, "g": G0}
MAG_UNITS = {"uT": 1.0, "nT": 1e-3, "G": 100.0, "mG": 0.1, "T": 1e6}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}

_ALIASES = {
    "rad/s": "rad/s", "rads": "rad/s", "rad/sec": "rad/s", "rps": "rad/s",
    "deg/s": "deg/s", "dps": "deg/s", "°/s": "deg/s", "deg/sec": "deg/s", "degs": "deg/s",
    "m/s2": "m/s2", "m/s^2": "m/s2", "m/s²": "m/s2", "ms2": "m/s2", "m/s/s": "m/s2", "mps2": "m/s2",
    "g": "g", "gee": "g",
    "ut": "uT", "µt": "uT", "μt": "uT", "microtesla": "uT",
    "nt": "nT", "nanotesla": "nT",
    "gauss": "G", "mg": "mG", "mgauss": "mG", "milligauss": "mG", "tesla": "T",
    "s": "s", "sec": "s", "seconds": "s", "ms": "ms", "msec": "ms", "us": "us", "µs": "us",
    "μs": "us", "usec": "us", "ns": "ns",
}
_TABLES = {"gyr": GYR_UNITS, "acc": ACC_UNITS, "mag": MAG_UNITS, "t": TIME_UNITS}


def canonical(unit: str) -> str | None:
    """Canonical spelling of a unit name, or None if unknown. Case matters only
    where it must: 'G' (gauss) vs 'g' (gravity), 'T' vs 't'."""
    u = unit.strip().replace(" ", "")
    if u in ("G", "T", "mG"):
        return u
    return _ALIASES.get(u.lower())


def factor(kind: str, unit: str | None) -> float:
    """Factor converting `unit` to the internal unit of `kind` (gyr/acc/mag/t)."""
    table = _TABLES[kind]
    if unit is None:
        return 1.0
    c = canonical(unit)
    if c not in table:
        raise InputError(f"unknown {kind} unit {unit!r} (use one of: {', '.join(table)})")
    return table[c]
