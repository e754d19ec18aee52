"""mekf's online magnetometer offset (src/sd_magoff.c) on simulated motion: a magnet
stuck to the sensor mid-run, a start inside that period, and an undisturbed run it must
leave exactly alone. (Chosen and checked here, on simulation; BROAD trial 32 is the one
shared trial with such a magnet.)"""
import numpy as np
import pytest

import strapdown
from strapdown.analysis import evaluate as ev
from strapdown.sensors import simulate

MAGNET = np.array([-12.0, 4.0, 25.0])  # uT, body frame: about half the field


def _heading_rms(q, q_ref, sel):
    e = np.degrees(ev.error_angles(q, q_ref)["heading"])[sel]
    return float(np.sqrt(np.nanmean(e * e)))


@pytest.mark.parametrize("seed", [1, 3])
def test_a_magnet_fixed_to_the_sensor_is_tracked(seed):
    rec = simulate("random", rate=50, duration=120, seed=seed)
    mag = rec.mag.copy()
    mag[(rec.t >= 30) & (rec.t < 90)] += MAGNET  # stuck on at 30 s, off at 90 s
    k = rec.t >= 40  # the recording starts with the magnet on, in motion
    later = rec.t[k] >= 60
    kw = dict(t=rec.t[k], mag_ref=rec.meta["mag_ref_ned"])
    tracked = strapdown.estimate(rec.gyr[k], rec.acc[k], mag[k], **kw)
    plain = strapdown.estimate(rec.gyr[k], rec.acc[k], mag[k], mag_off_rw=0.0, **kw)
    # the heading is right within 20 s, and stays right when the magnet is taken off;
    # without the offset it follows the magnet (measured: 0.2-0.7 deg against 8-25 deg)
    assert _heading_rms(tracked, rec.q_ref[k], later) < 1.5
    assert _heading_rms(plain, rec.q_ref[k], later) > 5.0


def test_an_undisturbed_field_is_left_alone():
    rec = simulate("random", rate=50, duration=60, seed=2)
    kw = dict(t=rec.t, mag_ref=rec.meta["mag_ref_ned"])
    r = strapdown.estimate(rec.gyr, rec.acc, rec.mag, return_state=True, **kw)
    plain = strapdown.estimate(rec.gyr, rec.acc, rec.mag, mag_off_rw=0.0, **kw)
    np.testing.assert_array_equal(r.q, plain)
    assert r.params["mag_off_rw"] == 0.02
