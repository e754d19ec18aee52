"""Gyroscope bias from an initial rest period: the mean rate while the sensor
has not yet moved. The rest period is found from the data (rates and specific
force stay at their starting values) or given in seconds."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError

MIN_REST_S = 0.5
GYR_TOL = np.radians(2.0)   # rad/s departure from the start that ends the rest
ACC_TOL = 0.3               # m/s^2 departure of |acc|
SMOOTH_S = 0.1              # moving-average window for the rest test


@dataclass
class GyroBias:
    bias: np.ndarray         # (3,) rad/s
    std: np.ndarray          # (3,) rad/s, sample spread over the rest period
    stderr: np.ndarray       # (3,) rad/s, uncertainty of the mean (white-noise assumption)
    rest_s: float            # seconds used
    samples: int
    detected: bool           # True when the rest period was found from the data

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("bias", "std", "stderr"):
            d[k] = [float(v) for v in d[k]]
        d["units"] = "rad/s"
        return d


def _smooth(x: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return x
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    out = (c[k:] - c[:-k]) / k
    return np.vstack([np.repeat(out[:1], k - 1, axis=0), out])  # causal, padded at the start


def rest_length(t, gyr, acc, gyr_tol=GYR_TOL, acc_tol=ACC_TOL) -> int:
    """Number of samples from the start while the sensor stays at rest."""
    n = len(t)
    rate = 1.0 / np.median(np.diff(t))
    k = max(1, int(round(SMOOTH_S * rate)))
    ok = np.isfinite(gyr).all(1) & np.isfinite(acc).all(1)
    g, a = gyr[ok], acc[ok]
    idx = np.flatnonzero(ok)
    if len(g) < 2 * k:
        return 0
    g0 = np.median(g[: 2 * k], axis=0)
    a0 = np.median(np.linalg.norm(a[: 2 * k], axis=1))
    gs = _smooth(g - g0, k)
    an = _smooth(np.linalg.norm(a, axis=1, keepdims=True) - a0, k)[:, 0]
    moving = (np.linalg.norm(gs, axis=1) > gyr_tol) | (np.abs(an) > acc_tol)
    first = np.flatnonzero(moving)
    end = idx[first[0]] if len(first) else n
    # back off one window: the smoothed test reacts late to the start of motion
    return int(max(0, end - k))


def estimate(t, gyr, acc=None, rest_s: float | None = None) -> GyroBias:
    """Bias from the first `rest_s` seconds, or from the detected initial rest."""
    t = np.asarray(t, float)
    gyr = np.asarray(gyr, float)
    if len(t) < 2:
        raise InputError("gyro bias: fewer than 2 samples")
    if rest_s is not None:
        if not rest_s > 0:
            raise InputError(f"rest period must be > 0 s, got {rest_s}")
        m = int(np.searchsorted(t, t[0] + rest_s, side="right"))
        detected = False
        if acc is not None:
            auto = rest_length(t, gyr, np.asarray(acc, float))
            if auto < 0.9 * m:
                raise InputError(f"the sensor moves {t[auto] - t[0]:.2f} s after the start, within "
                                 f"the {rest_s:g} s rest period given")
    else:
        if acc is None:
            raise InputError("gyro bias: give the rest duration or the accelerometer to detect it")
        m = rest_length(t, gyr, np.asarray(acc, float))
        detected = True
    seg = gyr[:m]
    seg = seg[np.isfinite(seg).all(1)]
    dur = float(t[min(m, len(t)) - 1] - t[0]) if m else 0.0
    if dur < MIN_REST_S or len(seg) < 10:
        raise InputError(f"no initial rest period of at least {MIN_REST_S} s (found {dur:.2f} s): "
                         f"keep the sensor still at the start of the log")
    std = seg.std(0, ddof=1)
    return GyroBias(seg.mean(0), std, std / np.sqrt(len(seg)), dur, int(len(seg)), detected)
