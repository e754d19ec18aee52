"""The gyro matrix fit (strapdown.calibration.gyro_matrix) on simulated sessions, no simavr:
it recovers a known sensitivity/cross-axis matrix from the guided session's turns, from
gravity alone and with the field, and refuses sessions that cannot determine it.

Mutants tried (each fails test_recovers_a_known_matrix): the rate multiplied by G^T
instead of G in _Turns.rotations; the directions carried with dR instead of dR^T in the
residual (the fit ends far from the truth or is refused as "poses disagree")."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strapdown.calibration import gyro_matrix as gm
from strapdown.board import session as C
from strapdown.errors import InputError

NOISE = np.radians(0.38)  # ITG-3200 total rms noise (datasheet)


def session(S, rate=50.0, seed=1, bias=(0.0, 0.0, 0.0), poses=None):
    """The guided session (board.session.session_poses) read by a gyro with sensitivity
    matrix S, white noise and a residual offset; returns t, gyr, windows, acc means
    (unit-free directions suffice) and field means."""
    t, R, windows = C.session_poses(2.0, rate=rate)
    dt = np.diff(t)
    rv = (R[:-1].inv() * R[1:]).as_rotvec() / dt[:, None]
    w = np.vstack([rv, rv[-1:]])
    rng = np.random.default_rng(seed)
    gyr = w @ np.asarray(S).T + np.asarray(bias) + rng.normal(0.0, NOISE, w.shape)
    acc = R.inv().apply([0.0, 0.0, -9.80665])
    mag = R.inv().apply(C.SIM_MAG_REF)
    acc_m = np.array([acc[(t >= a) & (t <= b)].mean(0) for a, b in windows])
    mag_m = np.array([mag[(t >= a) & (t <= b)].mean(0) for a, b in windows])
    return t, gyr, windows, acc_m, mag_m


# a gyro at the ITG-3200's typical tolerances: scale +-2 %, cross-axis +-0.7 %, not symmetric
S_TRUE = np.array([[1.018, 0.006, -0.004], [-0.005, 0.984, 0.007], [0.003, -0.006, 1.011]])
G_TRUE = np.linalg.inv(S_TRUE)


@pytest.mark.parametrize("with_mag", [False, True])
def test_recovers_a_known_matrix(with_mag):
    t, gyr, win, acc, mag = session(S_TRUE, bias=np.radians([1.5, -2.0, 1.0]))
    fit = gm.fit(t, gyr, win, acc, mag if with_mag else None)
    G = np.reshape(fit["gyr_matrix"], (3, 3))
    assert fit["used_mag"] == with_mag and fit["turns"] == 6
    # 0.3 % of the rate (the noise's share over six turns is ~0.1-0.2 %): well inside the
    # 0.4-2 % errors being removed, and the identity or the transpose fail it
    assert np.abs(G - G_TRUE).max() < 3e-3, G - G_TRUE
    assert np.abs(np.eye(3) - G_TRUE).max() > 1e-2
    assert fit["residual_deg_after"] < 0.1 < fit["residual_deg_before"]
    # the residual offset: the still poses' mean (700 samples: 2.5e-4 rad/s of noise)
    assert np.allclose(fit["bias_removed"], np.radians([1.5, -2.0, 1.0]), atol=1.5e-3)


def test_composes_with_the_matrix_the_board_already_applies():
    """A board already holding G0 sends G0-multiplied rates; the new matrix is G_fit G0."""
    G0 = np.array([[1.01, 0.002, 0], [0, 0.995, 0], [0, 0, 1.004]])
    t, gyr, win, acc, _ = session(S_TRUE)
    fit = gm.fit(t, gyr @ G0.T, win, acc)
    G = np.reshape(gm.compose(fit["gyr_matrix"], G0.ravel()), (3, 3))
    assert np.abs(G - G_TRUE).max() < 3e-3


def test_accelerometer_face_order_is_the_session():
    """Every face up once (the accelerometer's six-position fit), each turn a quarter turn."""
    ups = np.array([u for _, u in gm.SESSION], float)
    assert {tuple(u) for u in ups} == {(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1),
                                       (0, 0, -1)}
    assert np.all(np.sum(ups[1:] * ups[:-1], axis=1) == 0)


def test_refuses_moves_that_cannot_determine_it():
    """The six faces in the accelerometer's own order (three half turns): gravity cannot see
    every entry -> one-line 'singular fit' error."""
    from strapdown.calibration import accel
    t = np.arange(0.0, 30.0, 0.02)
    keys, ups = [], [np.array(u, float) for _, u in accel.FACES]
    for up in ups:
        r, _ = Rotation.align_vectors([[0, 0, -1.0]], [up])
        keys.append(r)
    from scipy.spatial.transform import Slerp
    kt = np.repeat(np.arange(len(ups)) * 5.0, 2) + np.tile([0.0, 3.5], len(ups))
    R = Slerp(kt, Rotation.concatenate([k for k in keys for _ in range(2)]))(t[t <= kt[-1]])
    t = t[t <= kt[-1]]
    rv = (R[:-1].inv() * R[1:]).as_rotvec() / np.diff(t)[:, None]
    gyr = np.vstack([rv, rv[-1:]]) @ S_TRUE.T
    win = [(a + 0.3, a + 3.2) for a in np.arange(len(ups)) * 5.0]
    acc = np.array([R[(t >= a) & (t <= b)].inv().apply([0, 0, -9.8]).mean(0) for a, b in win])
    with pytest.raises(InputError, match="singular fit"):
        gm.fit(t, gyr, win, acc)


def test_refuses_bad_sessions():
    t, gyr, win, acc, mag = session(S_TRUE)
    with pytest.raises(InputError, match="too few turns: 4"):
        gm.fit(t, gyr, win[:5], acc[:5])
    rocked = acc.copy()  # pose 4 measured 8 deg off what the turns reach (a face rocked)
    rocked[3] = Rotation.from_rotvec([0, np.radians(8.0), 0]).apply(acc[3])  # (-x up)
    with pytest.raises(InputError, match="poses disagree"):
        gm.fit(t, gyr, win, rocked)
    bad = gyr.copy()
    bad[100] = np.nan
    with pytest.raises(InputError, match="not finite"):
        gm.fit(t, bad, win, acc)
    with pytest.raises(InputError, match="one accelerometer mean"):
        gm.fit(t, gyr, win, acc[:-1])
    gap = np.ones(len(t), bool)  # frames lost inside a turn
    gap[(t > win[2][1] + 0.3) & (t < win[2][1] + 0.6)] = False
    with pytest.raises(InputError, match="samples missing"):
        gm.fit(t[gap], gyr[gap], win, acc)
    still = np.zeros_like(gyr)  # no turn at all between the poses
    with pytest.raises(InputError, match="too few turns"):
        gm.fit(t, still, win, acc)
