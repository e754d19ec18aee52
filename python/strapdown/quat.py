"""Quaternions as rows of an (N, 4) array: Hamilton, scalar first [w, x, y, z], body ->
navigation (docs/conventions.md). Products, DCMs and Euler angles are the C core's
(float64); this module is the one place the rest of the package takes them from."""
from __future__ import annotations

import numpy as np

from . import _core64 as _c


def _rows(q) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(q, float).reshape(-1, 4))


def mul(a, b) -> np.ndarray:
    """Row-wise Hamilton product a (x) b; either side may be one quaternion (broadcast)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    shape = np.broadcast_shapes(a.shape, b.shape)
    a = np.broadcast_to(a, shape).reshape(-1, 4)
    b = np.broadcast_to(b, shape).reshape(-1, 4)
    return np.asarray(_c.quat_mul(_rows(a), _rows(b))).reshape(shape)


def conj(q) -> np.ndarray:
    """The inverse rotation of unit quaternions."""
    return np.asarray(q, float) * np.array([1.0, -1.0, -1.0, -1.0])


def log(q) -> np.ndarray:
    """Half rotation vectors (N, 3) of unit quaternions, the shortest way."""
    q = _rows(q)
    q = np.where(q[:, :1] < 0, -q, q)  # q and -q are the same rotation
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1)
    ang = np.arctan2(s, q[:, 0])  # half angle in [0, pi/2]
    # ang / s -> 1 as s -> 0; np.where avoids 0/0 on static samples
    k = np.where(s > 1e-300, ang / np.where(s > 1e-300, s, 1.0), 1.0)
    return v * k[:, None]


def exp(r) -> np.ndarray:
    """Unit quaternions exp([0, r]) of (N, 3) half rotation vectors."""
    r = np.asarray(r, float).reshape(-1, 3)
    a = np.linalg.norm(r, axis=1)
    sinc = np.sinc(a / np.pi)  # sin(a)/a, exact at a = 0
    return np.hstack([np.cos(a)[:, None], r * sinc[:, None]])


def angle(a, b) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions, row-wise; NaN rows stay NaN."""
    return 2.0 * np.linalg.norm(log(mul(conj(a), b)), axis=1)


def sign_continuous(q) -> np.ndarray:
    """q with signs flipped so that consecutive rows have a positive dot product."""
    q = np.asarray(q, float)
    if len(q) < 2:
        return q
    d = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[False], d < 0])
    sign = np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)
    return q * sign[:, None]


def from_euler(e) -> np.ndarray:
    """(N, 3) ZYX [roll, pitch, yaw] rad -> (N, 4)."""
    return np.asarray(_c.euler_to_quat(np.ascontiguousarray(np.asarray(e, float).reshape(-1, 3))))


def euler_deg(q) -> np.ndarray:
    """(N, 3) ZYX roll, pitch, yaw in degrees."""
    return np.degrees(np.asarray(_c.quat_to_euler(_rows(q))))


def to_dcm(q) -> np.ndarray:
    """(N, 3, 3) rotation matrices R(q): v_nav = R v_body."""
    return np.asarray(_c.quat_to_dcm(_rows(q))).reshape(-1, 3, 3)
