"""Accelerometer offset and scale from still poses: the board held still with each axis
up and each axis down at least once (the guided session of `strapdown calibrate accel`
asks for seven, board.session).

    calibrated = A (raw - b)          (m/s^2, specific force)

At rest the calibrated reading is gravity's reaction, of magnitude g. Two models:

- ``diag`` (default): b and a per-axis scale, A = diag(s). Found from the magnitudes
  alone (|A (a_i - b)| = g), so it does not care how well the faces were aligned with
  the vertical; six parameters from six or more poses.
- ``full``: b and a full 3x3 A (scale, cross-axis sensitivity, misalignment), from the
  faces' nominal directions (A (a_i - b) = g e_i, linear least squares). It takes the
  faces as the body frame, so the board must sit squarely on each face (a box side
  on a table); a tilted pose becomes a misalignment in A.

Refused with InputError (nothing is sent to a board): fewer than six poses or an axis
never up or never down ("too few positions"), a fit that the poses do not determine
(singular or ill-conditioned), poses that disagree (RMS residual over 2 % of g), and
results outside an ADXL345's tolerances (scale 0.8..1.25, offset 3 m/s^2).
"""
from __future__ import annotations

import numpy as np

from ..constants import G0
from ..errors import InputError

G = G0
# the six faces, each axis up and down: the axis that points up
FACES = [("+z", (0, 0, 1)), ("-z", (0, 0, -1)), ("+x", (1, 0, 0)), ("-x", (-1, 0, 0)),
         ("+y", (0, 1, 0)), ("-y", (0, -1, 0))]
# stillness of one pose: standard deviation per axis
STILL_ACC_STD = 0.15    # m/s^2 (ADXL345 noise at full resolution is ~0.04)
STILL_GYR_STD = 0.02    # rad/s (~1.1 deg/s; ITG-3200 noise ~0.007)
MIN_SAMPLES = 20
RESIDUAL_MAX = 0.02 * G
SCALE_RANGE = (0.8, 1.25)
OFFSET_MAX = 3.0


def stillness(acc: np.ndarray, gyr: np.ndarray | None = None) -> str | None:
    """None when the samples are a still pose, else why not (one line)."""
    acc = np.asarray(acc, float)
    ok = np.all(np.isfinite(acc), axis=1)
    if ok.sum() < MIN_SAMPLES:
        return f"only {int(ok.sum())} valid samples (need {MIN_SAMPLES})"
    s = acc[ok].std(axis=0)
    if s.max() > STILL_ACC_STD:
        return f"not still enough: accelerometer std {s.max():.3f} m/s^2 > {STILL_ACC_STD}"
    if gyr is not None:
        g = np.asarray(gyr, float)
        g = g[np.all(np.isfinite(g), axis=1)]
        if len(g) and g.std(axis=0).max() > STILL_GYR_STD:
            return f"not still enough: gyro std {np.degrees(g.std(axis=0).max()):.2f} deg/s > " \
                   f"{np.degrees(STILL_GYR_STD):.2f}"
    return None


def pose_mean(acc: np.ndarray) -> np.ndarray:
    acc = np.asarray(acc, float)
    return acc[np.all(np.isfinite(acc), axis=1)].mean(axis=0)


def _check_coverage(means: np.ndarray) -> None:
    if len(means) < 6:
        raise InputError(f"too few positions: {len(means)} (need the six faces)")
    missing = []
    for k, ax in enumerate("xyz"):
        if not np.any(means[:, k] > 0.5 * G):
            missing.append(f"+{ax}")
        if not np.any(means[:, k] < -0.5 * G):
            missing.append(f"-{ax}")
    if missing:
        raise InputError(f"too few positions: no pose with {', '.join(missing)} up")


def fit(means, faces=None, model: str = "diag") -> dict:
    """Offset b and matrix A from the still poses' mean readings (N, 3), m/s^2.
    faces: the nominal up-axis unit vector of each pose (needed for model 'full')."""
    a = np.asarray(means, float).reshape(-1, 3)
    if not np.all(np.isfinite(a)):
        raise InputError("a pose mean is not finite")
    _check_coverage(a)
    if model == "full":
        if faces is None or len(faces) != len(a):
            raise InputError("model 'full' needs the face of every pose")
        e = G * np.asarray(faces, float)
        X = np.column_stack([e, np.ones(len(a))])  # a_i = C e_i + b
        if np.linalg.matrix_rank(X) < 4 or np.linalg.cond(X) > 1e6:
            raise InputError("singular fit: the poses do not determine the 3x3 matrix")
        sol, *_ = np.linalg.lstsq(X, a, rcond=None)
        C, b = sol[:3].T, sol[3]
        if abs(np.linalg.det(C)) < 1e-6 or np.linalg.cond(C) > 1e3:
            raise InputError("singular fit: the accelerometer matrix is not invertible")
        A = np.linalg.inv(C)
        res = (a - b) @ A.T - e
        resid = np.linalg.norm(res, axis=1)
    elif model == "diag":
        from scipy.optimize import least_squares
        b0 = 0.5 * (a.max(0) + a.min(0))
        s0 = 2 * G / (a.max(0) - a.min(0))

        def r(p):
            return np.linalg.norm((a - p[:3]) * p[3:], axis=1) - G

        sol = least_squares(r, np.concatenate([b0, s0]), method="lm", xtol=1e-12, ftol=1e-12)
        J = sol.jac
        if np.linalg.matrix_rank(J) < 6 or np.linalg.cond(J) > 1e6:
            raise InputError("singular fit: the poses do not determine offset and scale")
        b, A = sol.x[:3], np.diag(sol.x[3:])
        resid = np.abs(r(sol.x))
    else:
        raise InputError(f"unknown model {model!r} (diag or full)")
    rms = float(np.sqrt(np.mean(resid ** 2)))
    if not np.all(np.isfinite(A)) or not np.all(np.isfinite(b)):
        raise InputError("singular fit: no finite solution")
    if rms > RESIDUAL_MAX:
        raise InputError(f"poses disagree: residual {rms:.3f} m/s^2 RMS > {RESIDUAL_MAX:.3f} "
                         f"(did the board move, or a face rock?)")
    s = np.sqrt(np.sum(A ** 2, axis=1))
    if s.min() < SCALE_RANGE[0] or s.max() > SCALE_RANGE[1] or np.abs(b).max() > OFFSET_MAX:
        raise InputError(f"fit outside an ADXL345's tolerances (scale {s.min():.3f}..{s.max():.3f}, "
                         f"offset {np.abs(b).max():.2f} m/s^2): repeat the poses")
    raw_norm_err = np.abs(np.linalg.norm(a, axis=1) - G)
    return {"acc_offset": [float(v) for v in b], "acc_matrix": [float(v) for v in A.ravel()],
            "model": model, "residual_rms": rms,
            "norm_error_before": float(np.sqrt(np.mean(raw_norm_err ** 2))),
            "norm_error_after": float(np.sqrt(np.mean((np.linalg.norm((a - b) @ A.T, axis=1) - G) ** 2))),
            "poses": len(a)}


def apply(cal: dict, acc: np.ndarray) -> np.ndarray:
    A = np.reshape(cal["acc_matrix"], (3, 3))
    return (np.asarray(acc, float) - np.asarray(cal["acc_offset"])) @ A.T
