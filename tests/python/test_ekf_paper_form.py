"""The C EKFs keep their covariance in the navigation frame (sd_kf.h,
docs/filters.md). This pins that they are the paper's filters: a textbook
implementation of section 3 in numpy (covariance of the quaternion's own
components, exact transition matrix, joint 4x4 / 7x7 update with an explicit
inverse) run on the same samples and TRIAD measurements gives the same
attitude."""
import numpy as np
import pytest

import strapdown
from strapdown.analysis.evaluate import error_angles
from strapdown.attitude import core as _core
from strapdown.sensors import simulate


def omega(w):
    p, q, r = w
    return np.array([[0, -p, -q, -r], [p, 0, r, -q], [q, -r, 0, p], [r, q, -p, 0]])


def xi(q):
    w, x, y, z = q
    return np.array([[-x, -y, -z], [w, -z, y], [z, w, -x], [-y, x, w]])


def paper_ekf(t, gyr, z, par, augmented):
    """Section 3 as written: x = q (+ b), P of the components, F and G of eq. 8."""
    n = 7 if augmented else 4
    N2 = np.asarray(par["gyr_noise"]) ** 2
    K2 = np.asarray(par["bias_rw"]) ** 2 if augmented else None
    R = np.diag(par["meas_var"])
    x = np.zeros(n)
    x[:4] = z[0] / np.linalg.norm(z[0])
    P = np.diag([par["p0"]] * 4 + ([par["p0_bias"]] * 3 if augmented else []))
    out = np.empty((len(t), 4))
    out[0] = x[:4]
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        w = gyr[k] - (x[4:] if augmented else 0)
        q = x[:4]
        a = np.linalg.norm(w) * dt / 2
        Phi = np.eye(4) * np.cos(a) + omega(w) * (np.sin(a) / np.linalg.norm(w) if a else dt / 2)
        F = np.eye(n)
        F[:4, :4] = Phi
        Q = np.zeros((n, n))
        G = xi(q) / 2
        Q[:4, :4] = G @ np.diag(N2) @ G.T * dt
        if augmented:
            F[:4, 4:] = -G * dt
            Q[4:, 4:] = np.diag(K2) * dt
        x[:4] = Phi @ q
        P = F @ P @ F.T + Q
        zk = z[k] if z[k] @ x[:4] >= 0 else -z[k]
        H = np.zeros((4, n))
        H[:, :4] = np.eye(4)
        Kg = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        x = x + Kg @ (zk - x[:4])
        P = (np.eye(n) - Kg @ H) @ P
        P = (P + P.T) / 2
        x[:4] /= np.linalg.norm(x[:4])
        out[k] = x[:4]
    return out


def angle_deg(a, b):
    return np.degrees(error_angles(a, b)["total"])  # the project's metric


def fast_spin(rate=40.0, duration=30.0, spin=12.0, seed=5):
    """A drone-like yaw spin (rad/s) with some wobble: 0.3 rad turned per
    step at 40 Hz, where a first-order covariance turn is visibly off."""
    from scipy.spatial.transform import Rotation as Rot
    rng = np.random.default_rng(seed)
    n = int(rate * duration)
    t = np.arange(n) / rate
    w = np.column_stack([0.5 * np.sin(0.3 * t), 0.4 * np.cos(0.2 * t), np.full(n, spin)])
    R = [Rot.identity()]
    for k in range(1, n):
        R.append(R[-1] * Rot.from_rotvec(w[k] / rate))
    R = Rot.concatenate(R)
    mag_ref = np.array([20.0, 0.0, 45.0])
    acc = R.inv().apply([0.0, 0.0, -9.81]) + 0.05 * rng.standard_normal((n, 3))
    mag = R.inv().apply(mag_ref) + 0.5 * rng.standard_normal((n, 3))
    gyr = w + 0.003 * rng.standard_normal((n, 3))
    return t, gyr, acc, mag, mag_ref


CASES = [("paper", "ekf", None, None), ("paper", "ekf_rw", None, None),
         ("paper", "ekf_rw", [0.02, -0.03, 0.01], None),
         # far from isotropic gyro noise: the body-frame noise must be rotated
         # into the navigation frame (left unrotated: 0.38 deg)
         ("random", "ekf", None, [1e-4, 3e-2, 3e-3]), ("random", "ekf_rw", None, [1e-4, 3e-2, 3e-3]),
         # 12 rad/s: the earlier body-frame form's first-order turn of P
         # (A = I - [th x]) was 0.4 deg off here
         ("spin", "ekf", None, None), ("spin", "ekf_rw", None, None)]


@pytest.mark.parametrize("profile,name,bias,gyr_noise", CASES)
def test_same_attitude_as_the_textbook_filter(profile, name, bias, gyr_noise):
    if profile == "spin":
        t, gyr, acc, mag, mag_ref = fast_spin()
    else:
        rec = simulate(profile, rate=40.0, seed=3, gyr_bias=bias, duration=60)
        t, gyr, acc, mag, mag_ref = rec.t, rec.gyr, rec.acc, rec.mag, rec.meta["mag_ref_ned"]
    z = strapdown.estimate(gyr, acc, mag, t=t, filter="triad", mag_ref=mag_ref)
    c = _core.core("float64")
    par = dict(c.kf_default_params())
    if gyr_noise:
        par["gyr_noise"] = gyr_noise
    q = strapdown.estimate(gyr, acc, mag, t=t, filter=name, mag_ref=mag_ref,
                           gyr_noise=par["gyr_noise"])
    ref = paper_ekf(t, gyr, z, par, name == "ekf_rw")
    # measured 0.00001-0.011 deg; the filters are 0.1-2 deg from the truth
    assert angle_deg(q, ref).max() < 0.02


def test_paper_covariance_is_recovered():
    """sd_kf_paper_cov turns the filter's P back into the paper's: symmetric,
    positive, and the radial direction (along q) as small as the filter's."""
    rec = simulate("paper", rate=40.0, seed=4, duration=20)
    c = _core.core("float64")
    P, Pp, x = c.ekf_rw_covariance(rec.t, rec.gyr, rec.acc, rec.mag, np.array([0.0, 0, -1]),
                                     np.asarray(rec.meta["mag_ref_ned"], float))
    np.testing.assert_allclose(Pp, Pp.T, atol=1e-18)
    assert np.linalg.eigvalsh(Pp).min() > 0
    q = x[:4]
    assert q @ Pp[:4, :4] @ q == pytest.approx(P[0, 0], rel=1e-9)
    np.testing.assert_allclose(np.linalg.eigvalsh(Pp), np.linalg.eigvalsh(P), rtol=1e-9)
