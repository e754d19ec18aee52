"""Reference vectors of TRIAD in the navigation frame.

Observation 1 is the accelerometer's specific force, whose direction at rest
is "up": [0, 0, -1] in NED, [0, 0, 1] in ENU. Observation 2 is the magnetic
field. Magnetic references are always given as north, east, down (the order of
the geomagnetic models) and converted to the frame here.
"""
from __future__ import annotations

import numpy as np

from ..errors import Fix, InputError
from ..frames import FRAMES, check_frame, ned_to_frame  # noqa: F401  (re-exported)


def acc_ref(frame: str) -> np.ndarray:
    return np.array([0.0, 0.0, -1.0 if check_frame(frame) == "ned" else 1.0])


def mag_ref_from_rest(t: np.ndarray, acc: np.ndarray, mag: np.ndarray, seconds: float = 1.0):
    """Reference field (N, E, D) with the dip seen in the first `seconds` of data.

    The device is assumed at rest there: gravity gives "down", the angle of the
    measured field below the horizontal is the dip, and heading is measured from
    magnetic north (declination zero). Returns (mag_ref_ned, info).
    """
    t = np.asarray(t, float)
    sel = t <= t[0] + seconds
    ok = sel & np.all(np.isfinite(acc), axis=1) & np.all(np.isfinite(mag), axis=1)
    if ok.sum() < 1:
        raise InputError("no finite accelerometer/magnetometer sample in the first second",
                         Fix("mag_ref", "N E D"))
    a = acc[ok].mean(axis=0)
    m = mag[ok].mean(axis=0)
    na, nm = np.linalg.norm(a), np.linalg.norm(m)
    if na < 1e-6 or nm < 1e-9:
        raise InputError("accelerometer or magnetometer reads zero in the first second",
                         Fix("mag_ref", "N E D"))
    down = -a / na
    sin_dip = float(np.clip(m @ down / nm, -1.0, 1.0))
    if abs(sin_dip) > 0.999:
        raise InputError("magnetic field parallel to gravity in the first second: no heading "
                         "reference", Fix("mag_ref", "N E D"))
    dip = np.arcsin(sin_dip)
    info = {"dip_deg": float(np.degrees(dip)), "norm_uT": float(nm),
            "acc_spread": float(np.std(np.linalg.norm(acc[ok], axis=1)))}
    return nm * np.array([np.cos(dip), 0.0, sin_dip]), info
