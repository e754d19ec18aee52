"""Truth trajectories: attitude q(t) body -> navigation and the translational
acceleration a_nav(t), sampled at t_k = k / rate, and the ideal sensor
signals they imply.

The ideal gyro sample k is the constant body rate that carries q_{k-1} to
q_k over dt (w_k = 2 log(q_{k-1}* (x) q_k) / dt), i.e. exactly what the C
kinematics (sd_kin_step: q <- q (x) exp([0, w dt/2])) integrate. Noise-free
integration of these rates therefore reproduces the truth to rounding.

Quaternion products, Euler and DCM conversions: strapdown.quat (the C core's).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import quat
from ..constants import G0
from ..errors import InputError


# The paper's initial condition read off its TRIAD (sec. 4.2):
# phi0 ~ -5.1 deg, theta0 ~ -8.2 deg, psi0 ~ 6 deg.
PAPER_EULER0_DEG = (-5.1, -8.2, 6.0)
# The paper's manoeuvres: yaw close to 90, pitch close to 45, roll close to
# 45 (absolute angles reached here), then the same in reverse order.
PAPER_TARGET_DEG = (45.0, 45.0, 90.0)   # roll, pitch, yaw
PAPER_REST0 = 5.0   # s at rest before the first motion (estimators take the dip from the first second)
PAPER_MOVE = 4.0    # s per single-axis motion
PAPER_REST = 5.0    # s at rest between motions
PAPER_REST_END = 6.0


@dataclass
class Trajectory:
    t: np.ndarray                   # (N,) s
    q: np.ndarray                   # (N, 4) body -> nav, w >= 0 not enforced (continuous sign)
    a_nav: np.ndarray               # (N, 3) m/s^2 translational acceleration in nav
    segments: list = field(default_factory=list)  # [(t0, t1, label)] for plots/tests


def rotate_to_body(q: np.ndarray, v_nav: np.ndarray) -> np.ndarray:
    """R(q)^T v for each row: navigation-frame vectors into the body frame."""
    R = quat.to_dcm(q)
    v = np.broadcast_to(v_nav, (len(q), 3))
    return np.einsum("nji,nj->ni", R, v)


# ---------------------------------------------------------------- ideal signals
def body_rates(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Gyro sample k = constant body rate taking q_{k-1} to q_k over t_k - t_{k-1}.

    Sample 0 (which the C batch uses only to initialise) repeats sample 1."""
    n = len(t)
    w = np.zeros((n, 3))
    if n < 2:
        return w
    dq = quat.mul(quat.conj(q[:-1]), q[1:])
    w[1:] = 2.0 * quat.log(dq) / np.diff(t)[:, None]
    w[0] = w[1]
    return w


def gravity(frame: str) -> np.ndarray:
    return np.array([0.0, 0.0, G0]) if frame == "ned" else np.array([0.0, 0.0, -G0])


def specific_force(q: np.ndarray, a_nav: np.ndarray, frame: str) -> np.ndarray:
    """What an ideal accelerometer reads: R(q)^T (a_nav - g_nav)."""
    return rotate_to_body(q, a_nav - gravity(frame))


# ---------------------------------------------------------------- profiles
def _smooth(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 0 -> 1 (zero rate and angular acceleration at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def paper_schedule():
    """Keyframes of the paper's test: (t_start, t_end, euler_index, target_deg, label)."""
    r0, p0, y0 = PAPER_EULER0_DEG
    rt, pt, yt = PAPER_TARGET_DEG
    moves = [(2, yt, "yaw to 90"), (1, pt, "pitch to 45"), (0, rt, "roll to 45"),
             (0, r0, "roll back"), (1, p0, "pitch back"), (2, y0, "yaw back")]
    out, t = [], PAPER_REST0
    for i, (axis, target, label) in enumerate(moves):
        out.append((t, t + PAPER_MOVE, axis, target, label))
        t += PAPER_MOVE + (PAPER_REST if i < len(moves) - 1 else PAPER_REST_END)
    return out, t  # t = natural duration (60 s)


def paper_duration() -> float:
    return paper_schedule()[1]


def paper(t: np.ndarray) -> Trajectory:
    """The paper's test motion: near level and north, yaw -> 90, pitch -> 45,
    roll -> 45, then back in reverse order; one Euler angle at a time, so each
    motion is a rotation about one physical axis, with rests between.
    Past the schedule the sensor rests; a shorter duration cuts it."""
    sched, _ = paper_schedule()
    e = np.tile(np.radians(PAPER_EULER0_DEG), (len(t), 1))
    cur = list(np.radians(PAPER_EULER0_DEG))
    segs = []
    for t0, t1, axis, target, label in sched:
        start, end = cur[axis], np.radians(target)
        s = _smooth((t - t0) / (t1 - t0))
        after = t >= t0
        e[after, axis] = start + (end - start) * s[after]
        cur[axis] = end
        segs.append((t0, t1, label))
    return Trajectory(t, quat.sign_continuous(quat.from_euler(e)), np.zeros((len(t), 3)), segs)


def static(t: np.ndarray, euler_deg=(0.0, 0.0, 0.0)) -> Trajectory:
    e = np.radians(np.asarray(euler_deg, float).reshape(3))
    q = np.tile(quat.from_euler(e)[0], (len(t), 1))
    return Trajectory(t, q, np.zeros((len(t), 3)), [(0.0, float(t[-1]) if len(t) else 0.0, "rest")])


def _random_signal(rng, t, n_axes, f_lo, f_hi, rms, n_terms=6):
    """Sum of random sinusoids per axis, scaled to the given RMS (smooth, vectorised)."""
    f = rng.uniform(f_lo, f_hi, (n_terms, n_axes))
    ph = rng.uniform(0.0, 2 * np.pi, (n_terms, n_axes))
    a = rng.uniform(0.5, 1.0, (n_terms, n_axes))
    a *= rms / np.sqrt(0.5 * np.sum(a * a, axis=0))        # RMS of a sinusoid sum
    out = np.zeros((len(t), n_axes))
    for j in range(n_terms):                                # n_terms, not samples
        out += a[j] * np.sin(2 * np.pi * f[j] * t[:, None] + ph[j])
    return out


def random(t: np.ndarray, rng: np.random.Generator, lin_acc: float = 0.0,
           angle_rms: float = 1.2, rest: float = 2.0, ramp: float = 2.0) -> Trajectory:
    """Smooth random rotation about all axes: q = q0 (x) exp(r(t)/2), r a sum
    of random sinusoids (0.03..0.25 Hz, RMS angle_rms rad per axis, which
    visits every orientation), after `rest` s at rest and a `ramp` s blend-in.
    Optional translational acceleration, RMS lin_acc m/s^2 per axis (0.1..1 Hz)."""
    if not np.isfinite(lin_acc) or lin_acc < 0:
        raise InputError("lin_acc must be a finite number >= 0 (m/s^2)")
    win = _smooth((t - rest) / ramp)[:, None] if ramp > 0 else (t >= rest)[:, None] * 1.0
    r = win * _random_signal(rng, t, 3, 0.03, 0.25, angle_rms)
    q0 = quat.from_euler(np.radians([PAPER_EULER0_DEG]))
    q = quat.sign_continuous(quat.mul(np.tile(q0, (len(t), 1)), quat.exp(0.5 * r)))
    a = np.zeros((len(t), 3))
    if lin_acc > 0:
        a = win * _random_signal(rng, t, 3, 0.1, 1.0, lin_acc)
    return Trajectory(t, q, a, [(0.0, rest, "rest"), (rest, float(t[-1]) if len(t) else rest, "random")])
