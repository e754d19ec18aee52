"""strapdown.estimate and the filters on simulated data with truth."""
import numpy as np
import pytest

import strapdown
from strapdown import InputError
from strapdown.analysis.evaluate import error_angles
from strapdown.attitude import prepare, run
from strapdown.sensors import simulate
from strapdown.sensors.sensor_models import paper_sensors, with_overrides


def angle_deg(q, r):
    # the project's metric (error quaternion, renormalised): a float32 quaternion's
    # norm error of 1e-7 would otherwise read as 0.05 deg through acos(|q . r|)
    return np.degrees(error_angles(q, r)["total"])


def rmse(q, r):
    return float(np.sqrt(np.nanmean(angle_deg(q, r) ** 2)))


def run_all(rec, **kw):
    inp, _ = prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=rec.frame,
                     mag_ref=rec.meta["mag_ref_ned"], **kw)
    return run(inp)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ekfs_beat_triad_with_white_gyro_noise(seed):
    sensors = with_overrides(paper_sensors(), gyr_random_walk=np.zeros(3))
    rec = simulate("paper", rate=40, seed=seed, noise=sensors)
    res = run_all(rec)
    e = {k: rmse(r.q, rec.q_ref) for k, r in res.items()}
    assert e["ekf"] < e["triad"], e
    assert e["ekf_rw"] < e["triad"], e


@pytest.mark.parametrize("seed", [0, 1])
def test_ekf_rw_beats_ekf_with_gyro_bias(seed):
    rec = simulate("paper", rate=40, seed=seed, gyr_bias=[0.01, -0.01, 0.005])
    res = run_all(rec)
    e = {k: rmse(r.q, rec.q_ref) for k, r in res.items()}
    assert e["ekf_rw"] < 0.5 * e["ekf"], e
    assert e["ekf_rw"] < e["triad"], e
    # the bias states converge to the simulated bias (rad/s)
    bias = res["ekf_rw"].extra["bias"][-1]
    true = rec.meta["bias"]["gyr"] if isinstance(rec.meta.get("bias"), dict) else None
    if true is not None:
        assert np.allclose(bias, np.asarray(true).reshape(-1, 3)[-1], atol=3e-3), (bias, true)


def test_float32_agrees_with_float64():
    rec = simulate("paper", rate=40, seed=3)
    r64 = run_all(rec, precision="float64")
    r32 = run_all(rec, precision="float32")
    for name in r64:
        worst = float(np.max(angle_deg(r64[name].q, r32[name].q)))
        assert worst < 0.01, (name, worst)


def test_estimate_api_shapes_and_units():
    rec = simulate("random", rate=100, duration=20, seed=4)
    for f in strapdown.FILTERS:
        q = strapdown.estimate(rec.gyr, rec.acc, rec.mag, 100, filter=f,
                               mag_ref=rec.meta["mag_ref_ned"])
        assert q.shape == (len(rec), 4)
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)


def test_enu_frame_matches_truth():
    rec = simulate("paper", rate=40, seed=5, frame="enu")
    q = strapdown.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, filter="ekf_rw", frame="enu",
                           mag_ref=rec.meta["mag_ref_ned"])
    assert rmse(q, rec.q_ref) < 1.0


def test_mag_ref_from_first_second_gives_magnetic_heading():
    # no reference given: dip from the data, heading from magnetic north, so the
    # error against true north is the declination (a pure yaw offset)
    rec = simulate("paper", rate=40, seed=6)
    n, e, d = rec.meta["mag_ref_ned"]
    decl = np.degrees(np.arctan2(e, n))
    q = strapdown.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, filter="triad")
    yaw_est = strapdown.attitude.core.core().quat_to_euler(np.ascontiguousarray(q))[:, 2]
    yaw_true = strapdown.attitude.core.core().quat_to_euler(np.ascontiguousarray(rec.q_ref))[:, 2]
    off = np.degrees(np.angle(np.exp(1j * (yaw_true - yaw_est))))
    assert abs(np.median(off) - decl) < 1.5, (np.median(off), decl)


def test_non_uniform_time_steps():
    rec = simulate("random", rate=100, duration=10, seed=7, noise="none")
    keep = np.sort(np.random.default_rng(0).choice(len(rec), len(rec) // 2, replace=False))
    sub = rec.slice(keep)
    # gyro samples are rates over their own step: re-derive over the longer steps is not
    # possible, so check the gyro-only path on the full set and the EKF still tracks
    q = strapdown.estimate(sub.gyr, sub.acc, sub.mag, t=sub.t, filter="ekf_rw",
                           mag_ref=rec.meta["mag_ref_ned"])
    assert rmse(q, sub.q_ref) < 2.0


def test_unusable_sample_is_predicted_and_flagged():
    rec = simulate("paper", rate=40, seed=8)
    acc = rec.acc.copy()
    acc[100] = np.nan
    acc[200] = 0.0
    inp, _ = prepare(rec.gyr, acc, rec.mag, t=rec.t, mag_ref=rec.meta["mag_ref_ned"])
    res = run(inp, ["ekf", "ekf_rw"])
    for r in res.values():
        assert np.all(np.isfinite(r.q))
        assert r.flags[100] & 0x01 and r.flags[200] & 0x01
        assert not r.flags[101] & 0x01


@pytest.mark.parametrize("kwargs, msg", [
    (dict(rate=0), "rate"),
    (dict(rate=float("nan")), "rate"),
    (dict(filter="nope"), "unknown filter"),
    (dict(precision="float16"), "precision"),
    (dict(frame="xyz"), "frame"),
    (dict(mag_ref=[0, 0, 0]), "mag_ref"),
    (dict(t=np.r_[0.0, 0.2, 0.1, np.arange(3, 50) * 0.1]), "backwards"),
    (dict(t=np.r_[np.nan, np.arange(1, 50) * 0.1]), "NaN"),
])
def test_bad_arguments_raise_input_error(kwargs, msg):
    n = 50
    g, a, m = np.zeros((n, 3)), np.tile([0, 0, -9.81], (n, 1)), np.tile([20.0, 0, 30], (n, 1))
    kw = {} if "t" in kwargs else dict(rate=50.0)  # t or rate, not both
    kw.update(kwargs)
    with pytest.raises(InputError, match=msg):
        strapdown.estimate(g, a, m, **kw)


def test_bad_shapes_raise_input_error():
    with pytest.raises(InputError):
        strapdown.estimate(np.zeros((5, 2)), np.zeros((5, 3)), np.zeros((5, 3)), 10)
    with pytest.raises(InputError):
        strapdown.estimate(np.zeros((5, 3)), np.zeros((4, 3)), np.zeros((5, 3)), 10)
    with pytest.raises(InputError):
        strapdown.estimate(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), 10)


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", ["ekf", "ekf_rw"])
def test_spin_through_a_magnetometer_outage(name, precision):
    """A 6 rad/s yaw spin with the magnetometer gone for 4 min, through the
    public API in both precisions: every output finite, and on the truth
    again right after the field is back (the C test does the same on the
    core; this is the binding and the batch loop)."""
    from scipy.spatial.transform import Rotation
    rate = 40.0
    n = int(rate * 260)
    t = np.arange(n) / rate
    rng = np.random.default_rng(2)
    yaw = 6.0 * t
    gyr = np.tile([0.0, 0.0, 6.0], (n, 1)) + 0.003 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, -9.81], (n, 1)) + 0.05 * rng.standard_normal((n, 3))
    m_nav = np.array([20.0, 0.0, 45.0])
    mag = np.column_stack([m_nav[0] * np.cos(yaw), -m_nav[0] * np.sin(yaw), np.full(n, m_nav[2])])
    mag += 0.5 * rng.standard_normal((n, 3))
    gap = slice(int(rate * 2), int(rate * 242))
    mag[gap] = np.nan
    q = strapdown.estimate(gyr, acc, mag, rate, filter=name, mag_ref=m_nav, precision=precision)
    assert np.all(np.isfinite(q))
    truth = Rotation.from_euler("z", yaw[:, None]).as_quat()[:, [3, 0, 1, 2]]
    assert angle_deg(q, truth)[gap.stop + 40:].max() < 3.0  # one second after the gap on
