"""Navigation frames (docs/conventions.md): NED by default, ENU on request.
Magnetic references are given north, east, down (the geomagnetic models' order)
and converted to the frame here."""
import numpy as np

from .errors import InputError

FRAMES = ("ned", "enu")


def check_frame(frame: str) -> str:
    f = str(frame).lower()
    if f not in FRAMES:
        raise InputError(f"unknown frame {frame!r} (use ned or enu)")
    return f


def ned_to_frame(v_ned, frame: str) -> np.ndarray:
    """A [N, E, D] vector in the navigation frame's own axes (ENU: [E, N, -D])."""
    n, e, d = np.asarray(v_ned, float).reshape(3)
    return np.array([n, e, d]) if check_frame(frame) == "ned" else np.array([e, n, -d])
