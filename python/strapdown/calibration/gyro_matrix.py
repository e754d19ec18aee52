"""Gyroscope sensitivity and cross-axis matrix from the turns between still poses, after
Tedaldi, Pretto & Menegatti (2014), "A robust and easy to implement method for IMU
calibration without external equipments" (imu_tk):

    calibrated = G (raw - offset)          (rad/s)

Between two consecutive still poses k, k+1 the offset-free rate, multiplied by G, is
integrated (the C core's exact kinematics step, trapezoidal rate) to the turn's rotation
dR_k (body k -> body k+1). G is fitted (scipy least_squares) so that dR_k carries the
directions measured at rest in pose k into those of pose k+1:

    dR_k^T u_k = u_{k+1}      u: gravity's direction (accelerometer, calibrated),
                              and the field's (magnetometer) where it is calibrated

Gravity alone cannot see a turn's component about the vertical: each turn gives two
equations, the field a third. The residual gyro offset is the mean rate of the still
poses, subtracted first.

Refused with InputError (nothing is sent to a board): fewer than MIN_TURNS turns, a
turn too small to measure a scale, moves that do not determine the nine entries (the
Jacobian's condition number over COND_MAX: e.g. every turn about one axis), directions
that the fitted turns do not match (residual over RESIDUAL_MAX_DEG: moved during a
pose, a turn cut short), and a matrix outside an ITG-3200's tolerances.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError

# The guided session (`strapdown calibrate accel`): the accelerometer's six faces, each
# reached from the last by a 90-degree tip about a horizontal body axis, ending on a
# seventh pose. Each axis is turned about twice, with gravity along a different axis
# each time, so gravity alone determines all nine entries (of the orders that visit
# every face in 90-degree tips, six turns are the fewest that do; five never do).
SESSION = [("+z", (0, 0, 1)), ("-y", (0, -1, 0)), ("-z", (0, 0, -1)), ("-x", (-1, 0, 0)),
           ("+y", (0, 1, 0)), ("+x", (1, 0, 0)), ("-z", (0, 0, -1))]
MIN_TURNS = 5
MIN_TURN_DEG = 30.0        # a turn smaller than this measures no scale
COND_MAX = 50.0            # condition number of the fit's Jacobian (unit-free, see _fit)
RESIDUAL_MAX_DEG = 1.5     # RMS direction mismatch after the fit
ROW_RANGE = (0.8, 1.25)    # row norms of G: ITG-3200 sensitivity +-6 %, cross-axis +-2 %
MAG_DIP_STD_DEG = 1.0
GAP_MAX = 2.5              # a turn's samples further apart than this many periods: lost      # the field's angle to gravity must agree across poses to use it


def _kin():
    from ..attitude.core import core
    return core("float64")


def _chain(q: np.ndarray) -> np.ndarray:
    """(m, L, 4) quaternion increments -> (m, 4) products q_1 (x) q_2 (x) ... (x) q_L,
    by pairwise products (log2 L vectorised calls of the C core's quat_mul)."""
    c = _kin()
    m = q.shape[0]
    while q.shape[1] > 1:
        if q.shape[1] % 2:
            ident = np.zeros((m, 1, 4))
            ident[:, :, 0] = 1.0
            q = np.concatenate([q, ident], axis=1)
        h = q.shape[1] // 2
        q = np.asarray(c.quat_mul(np.ascontiguousarray(q[:, 0::2].reshape(-1, 4)),
                                  np.ascontiguousarray(q[:, 1::2].reshape(-1, 4)))).reshape(m, h, 4)
    return q[:, 0]


def turn_segments(t: np.ndarray, windows) -> list[np.ndarray]:
    """Sample indices of each turn: from the last sample of still window k to the
    first of window k+1 (both still ends included, so the whole move is inside)."""
    segs = []
    step = float(np.median(np.diff(t)))
    for k, ((a0, b0), (a1, b1)) in enumerate(zip(windows[:-1], windows[1:])):
        i0 = np.flatnonzero((t >= a0) & (t <= b0))
        i1 = np.flatnonzero((t >= a1) & (t <= b1))
        if not len(i0) or not len(i1) or i1[0] <= i0[-1]:
            raise InputError("still poses overlap or hold no samples")
        seg = np.arange(i0[-1], i1[0] + 1)
        gap = float(np.diff(t[seg]).max())
        if gap > GAP_MAX * step:  # a lost sample's rotation is lost from the integral
            raise InputError(f"samples missing in turn {k + 1} ({gap:.2f} s without one): "
                             f"repeat the session (link errors?)")
        segs.append(seg)
    return segs


class _Turns:
    """The turns' rate samples packed for one vectorised integration per evaluation."""

    def __init__(self, t, w, segs):
        L = max(len(s) for s in segs) - 1
        self.n = len(segs)
        self.w = np.zeros((self.n, L, 3))
        self.dt = np.zeros((self.n, L))
        for k, s in enumerate(segs):
            ws, ts = w[s], t[s]
            self.w[k, :len(s) - 1] = 0.5 * (ws[1:] + ws[:-1])  # trapezoidal rate
            self.dt[k, :len(s) - 1] = np.diff(ts)               # padding: dt 0, identity step
        self.ident = np.tile([1.0, 0.0, 0.0, 0.0], (self.n * L, 1))

    def rotations(self, G: np.ndarray) -> np.ndarray:
        """(n, 3, 3) body k -> body k+1 rotation matrices of the turns with matrix G."""
        c = _kin()
        wg = np.ascontiguousarray((self.w @ G.T).reshape(-1, 3))
        dq = np.asarray(c.kin_step(self.ident, wg, np.ascontiguousarray(self.dt.ravel())))
        q = _chain(dq.reshape(self.n, -1, 4))
        return np.asarray(c.quat_to_dcm(np.ascontiguousarray(q))).reshape(self.n, 3, 3)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def mag_usable(acc_means, mag_means) -> tuple[bool, float]:
    """Whether the field's directions can join the fit: the angle between the field and
    gravity (the dip) agrees across the poses, as it does for a calibrated magnetometer
    in a clean field. Returns (usable, spread in deg)."""
    if mag_means is None:
        return False, float("nan")
    m = np.asarray(mag_means, float)
    if not np.all(np.isfinite(m)):
        return False, float("nan")
    dip = np.degrees(np.arccos(np.clip(np.sum(_unit(acc_means) * _unit(m), axis=1), -1, 1)))
    s = float(np.std(dip))
    return s <= MAG_DIP_STD_DEG, s


def fit(t, gyr, windows, acc_means, mag_means=None) -> dict:
    """G from a session of still poses and the turns between them.

    t (n,) s, gyr (n, 3) rad/s with the offsets removed as the board sends it; windows:
    the still (start, end) of each pose in time order; acc_means (N, 3) the calibrated
    accelerometer's mean of each pose; mag_means (N, 3) the calibrated magnetometer's, or
    None for gravity only. Returns gyr_matrix (9, row-major), the residual gyro offset
    removed (rad/s) and the fit's figures."""
    from scipy.optimize import least_squares
    t = np.asarray(t, float)
    w = np.asarray(gyr, float)
    a = np.asarray(acc_means, float).reshape(-1, 3)
    if w.ndim != 2 or w.shape[1] != 3 or len(t) != len(w):
        raise InputError("gyro samples must be (N, 3) with one time each")
    if len(windows) != len(a):
        raise InputError("one accelerometer mean per still pose is needed")
    if len(windows) - 1 < MIN_TURNS:
        raise InputError(f"too few turns: {len(windows) - 1} (need {MIN_TURNS})")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(w)) and np.all(np.isfinite(a))):
        raise InputError("gyro or accelerometer samples are not finite (sensor errors?)")
    if np.any(np.diff(t) <= 0):
        raise InputError("sample times do not increase")
    still = np.zeros(len(t), bool)
    for a0, b0 in windows:
        still |= (t >= a0) & (t <= b0)
    bias = w[still].mean(axis=0)
    w = w - bias
    segs = turn_segments(t, windows)
    turns = _Turns(t, w, segs)
    use_mag, dip_std = mag_usable(a, mag_means)
    dirs = [_unit(a)] + ([_unit(mag_means)] if use_mag else [])

    def resid(p):
        R = turns.rotations(p.reshape(3, 3))
        return np.concatenate([(np.einsum("kji,kj->ki", R, u[:-1]) - u[1:]).ravel()
                               for u in dirs])

    eye = np.eye(3).ravel()
    ang = np.degrees(np.linalg.norm(np.sum(turns.w * turns.dt[..., None], axis=1), axis=1))
    if ang.min() < MIN_TURN_DEG:
        raise InputError(f"too few turns: turn {int(np.argmin(ang)) + 1} is {ang.min():.0f} deg "
                         f"(need {MIN_TURN_DEG:.0f}; turn the board to the next pose)")
    r0 = resid(eye)
    sol = least_squares(resid, eye, method="lm", x_scale=1.0, xtol=1e-12, ftol=1e-12)
    # unit-free: a change of 1 in any entry of G turns the directions by about the turn
    # angles, so a well-posed session has singular values near the turn size (~1 rad)
    sv = np.linalg.svd(sol.jac, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if not cond <= COND_MAX:
        raise InputError(f"singular fit: the turns do not determine the gyro matrix (condition "
                         f"{cond:.0f} > {COND_MAX:.0f}; turn about every axis"
                         f"{'' if use_mag else ', or calibrate the magnetometer first'})")
    G = sol.x.reshape(3, 3)
    m = len(dirs) * 3 * turns.n

    def rms_deg(r):  # |u' - u| is the angle between two unit vectors, to first order
        return float(np.degrees(np.sqrt(np.sum(r ** 2) / (m / 3))))

    after = rms_deg(sol.fun)
    if not np.all(np.isfinite(G)):
        raise InputError("singular fit: no finite solution")
    if after > RESIDUAL_MAX_DEG:
        raise InputError(f"poses disagree: direction residual {after:.2f} deg RMS > "
                         f"{RESIDUAL_MAX_DEG} (did the board move during a pose?)")
    rows = np.linalg.norm(G, axis=1)
    if rows.min() < ROW_RANGE[0] or rows.max() > ROW_RANGE[1]:
        raise InputError(f"fit outside an ITG-3200's tolerances (row norms {rows.min():.3f}.."
                         f"{rows.max():.3f}): repeat the poses")
    return {"gyr_matrix": [float(v) for v in G.ravel()], "bias_removed": [float(v) for v in bias],
            "turns": int(turns.n), "turn_deg": [float(v) for v in ang], "used_mag": bool(use_mag),
            "mag_dip_std_deg": dip_std, "condition": cond, "residual_deg_before": rms_deg(r0),
            "residual_deg_after": after}


def compose(fit_matrix, board_matrix) -> list[float]:
    """The matrix the board must hold when the fit ran on rates it had already multiplied
    by board_matrix: G_new = G_fit G_board."""
    G = np.reshape(fit_matrix, (3, 3)) @ np.reshape(board_matrix, (3, 3))
    return [float(v) for v in G.ravel()]


def apply(cal: dict, gyr: np.ndarray) -> np.ndarray:
    """Rates (offset removed) through the calibration's gyro matrix."""
    return np.asarray(gyr, float) @ np.reshape(cal["gyr_matrix"], (3, 3)).T
