"""Two design claims of the mekf (docs/filters.md) pinned by their consequences:
the magnetometer corrects heading only, and the output is propagated over
h = latency + (sample_delay - 1/2) dt."""
import numpy as np
import pytest

import strapdown
from strapdown.sensors.simulator import simulate

G = 9.80665


def _dcm(q):
    """Body -> navigation rotation matrices of (N, 4) [w, x, y, z] quaternions."""
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


@pytest.mark.parametrize("latency, sample_delay", [(0.0, 0.5), (0.004, 0.5), (0.01, 0.5),
                                                   (0.0, 0.0), (0.004, 1.0)])
def test_output_leads_the_state_by_latency_plus_sample_delay_minus_half_step(latency, sample_delay):
    """A level sensor turning about z at a constant rate, no magnetometer (heading from the
    gyro alone, 0 at the first sample): after the start the output yaw is w (t - t0 + h)
    with h = latency + (sample_delay - 1/2) dt. Dropping the -1/2 dt term (h = latency +
    sample_delay dt) puts every case 0.29 deg (w dt / 2) off: this test fails then."""
    rate, w, n = 50.0, 0.5, 400
    dt = 1 / rate
    t = np.arange(n) * dt
    gyr = np.tile([0.0, 0.0, w], (n, 1))
    acc = np.tile([0.0, 0.0, -G], (n, 1))
    q = strapdown.estimate(gyr, acc, None, rate=rate, filter="mekf", latency=latency,
                           sample_delay=sample_delay)
    yaw = np.unwrap(2 * np.arctan2(q[:, 3], q[:, 0]))  # level: q = [cos(y/2), 0, 0, sin(y/2)]
    h = latency + (sample_delay - 0.5) * dt
    err = np.degrees(yaw[1:] - w * (t[1:] + h))
    assert np.abs(err).max() < 0.01, (np.abs(err).max(), np.degrees(w * h))


def test_the_magnetometer_never_tilts_the_estimate():
    """Paper motion at 50 Hz: one magnetometer sample mid-motion turned by 3 deg about the
    navigation vertical (a pure heading error). The estimate at that sample changes in
    heading but not in inclination (< 1e-5 deg, round-off): the magnetometer enters as a
    heading measurement only. A magnetometer update that can tilt the estimate (a vector
    update of the field direction) fails this. (Masking the heading update's gain on the
    tilt states, or not, makes no measurable difference on this motion: tried, the
    filter's tilt-heading covariance stays near zero.)"""
    rec = simulate("paper", rate=50, duration=40, seed=4)
    kw = dict(rate=50, filter="mekf", mag_ref=rec.meta["mag_ref_ned"], latency=0.0,
              sample_delay=0.5)  # h = 0: the output is the state
    q0 = strapdown.estimate(rec.gyr, rec.acc, rec.mag, **kw)
    R = _dcm(rec.q_ref)
    a = np.radians(3.0)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    moved = []
    for k in (900, 1300, 1700):  # 18, 26, 34 s: turning
        mag = rec.mag.copy()
        mag[k] = R[k].T @ Rz @ R[k] @ mag[k]
        q1 = strapdown.estimate(rec.gyr, rec.acc, mag, **kw)
        assert np.array_equal(q0[:k], q1[:k])
        v0, v1 = _dcm(q0[k:k + 1])[0].T[:, 2], _dcm(q1[k:k + 1])[0].T[:, 2]  # up in body axes
        tilt = np.degrees(np.arccos(np.clip(v0 @ v1, -1, 1)))
        dq = abs(q0[k] @ q1[k])
        turn = np.degrees(2 * np.arccos(min(dq, 1.0)))
        moved.append(turn)
        assert tilt < 1e-5, (k, tilt, turn)
    assert min(moved) > 1e-3, moved  # the updates happened (not rejected as a disturbance)
