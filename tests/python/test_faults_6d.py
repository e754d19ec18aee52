"""Faults survived, not hidden, through the public API: a gyro outage (the
attitude held, its uncertainty grown), no magnetometer (6D: tilt from gravity,
heading from the gyro, flagged), results with bias and flags, and parameters
checked by name and by value."""
import numpy as np
import pytest

import strapdown
from strapdown import InputError
from strapdown.analysis.evaluate import error_angles
from strapdown.attitude import FLAGS, prepare, run
from strapdown.sensors import simulate

OURS = ["triad", "gyro", "ekf", "ekf_rw"]


@pytest.fixture(scope="module")
def paper():
    return simulate("paper", rate=50.0, seed=11, duration=60)


def deg(q, truth, kind="total"):
    return np.degrees(error_angles(q, truth)[kind])


@pytest.mark.parametrize("name", ["ekf", "ekf_rw"])
def test_gyro_outage_reconverges_within_5_s(paper, name):
    """The gyro NaN for 10 s of the paper motion (20-30 s), then back: from 5 s
    after its return the error is <= 3 deg (issue figure) and no worse than
    the same run without the outage. ekf has no bias state, so the paper's
    gyro random walk makes it drift by itself (7 deg by 60 s with or without
    an outage): for it the 3 deg bar holds over the 5 s that follow.
    With gap_noise = 0 (P shrinking while nothing is propagated: the
    overconfident filter) the same run is 10-47 deg off, so the test kills
    that mutant (also tried in C: qgap forced to 0)."""
    rec, rate = paper, 50
    gyr = rec.gyr.copy()
    gyr[20 * rate:30 * rate] = np.nan
    kw = dict(t=rec.t, filter=name, mag_ref=rec.meta["mag_ref_ned"], frame=rec.frame,
              return_state=True)
    r = strapdown.estimate(gyr, rec.acc, rec.mag, **kw)
    assert np.isfinite(r.q).all()
    assert r.flag("bad_gyro")[20 * rate:30 * rate].all()
    after = deg(r.q, rec.q_ref)[35 * rate:]
    assert after[:(5 if name == "ekf" else 25) * rate].max() <= 3.0, after.max()
    plain = strapdown.estimate(rec.gyr, rec.acc, rec.mag, **kw)
    assert after.max() <= deg(plain.q, rec.q_ref)[35 * rate:].max() + 0.5
    held = strapdown.estimate(gyr, rec.acc, rec.mag, gap_noise=0.0, **kw)
    assert deg(held.q, rec.q_ref)[35 * rate:40 * rate].max() > 3.0


def incl_rms(q, truth, sl=slice(None)):
    return float(np.sqrt(np.mean(deg(q, truth, "inclination")[sl] ** 2)))


@pytest.mark.parametrize("name", OURS)
def test_no_magnetometer_is_6d(paper, name):
    """mag=None and an all-NaN magnetometer are the same run: tilt from
    gravity, never NaN, every sample flagged no_mag (gyro: its start), yaw 0
    at the start. Inclination as good as with the magnetometer (the paper's
    gyro random walk makes ekf and gyro drift by themselves, 6D or 9D) and
    <= 1 deg RMS for ekf_rw (issue figure)."""
    rec = paper
    kw = dict(t=rec.t, filter=name, frame=rec.frame, return_state=True)
    r = strapdown.estimate(rec.gyr, rec.acc, None, **kw)
    r_nan = strapdown.estimate(rec.gyr, rec.acc, np.full_like(rec.mag, np.nan), **kw)
    np.testing.assert_array_equal(r.q, r_nan.q)
    np.testing.assert_array_equal(r.flags, r_nan.flags)
    assert np.isfinite(r.q).all()
    assert r.flag("no_mag")[0] and (name == "gyro" or r.flag("no_mag").all())
    assert abs(r.euler_deg[0, 2]) < 1e-6
    full = strapdown.estimate(rec.gyr, rec.acc, rec.mag, mag_ref=rec.meta["mag_ref_ned"], **kw)
    assert incl_rms(r.q, rec.q_ref) <= 1.1 * incl_rms(full.q, rec.q_ref) + 0.1
    if name == "ekf_rw":
        assert incl_rms(r.q, rec.q_ref) <= 1.0


def test_6d_inputs_say_heading_is_gyro_only(paper):
    inp, info = prepare(paper.gyr, paper.acc, None, t=paper.t)
    assert info["heading"] == "gyro only" and not inp.has_mag
    inp, info = prepare(paper.gyr, paper.acc, paper.mag, t=paper.t)
    assert "heading" not in info and inp.has_mag


def test_magnetometer_lost_midway_keeps_tilt_and_flags_it(paper):
    rec, rate = paper, 50
    mag = rec.mag.copy()
    mag[20 * rate:40 * rate] = np.nan
    kw = dict(t=rec.t, frame=rec.frame, mag_ref=rec.meta["mag_ref_ned"])
    res = run(prepare(rec.gyr, rec.acc, mag, **kw)[0], ["ekf", "ekf_rw"])
    full = run(prepare(rec.gyr, rec.acc, rec.mag, **kw)[0], ["ekf", "ekf_rw"])
    for r in res.values():
        gap = slice(20 * rate, 40 * rate)
        assert (r.flags[gap] & FLAGS["no_mag"]).all() and not (r.flags[45 * rate:] & FLAGS["no_mag"]).any()
        assert incl_rms(r.q, rec.q_ref, gap) <= 1.1 * incl_rms(full[r.name].q, rec.q_ref, gap) + 0.1
    # with the field back, ekf_rw is on the truth again (ekf drifts: no bias state)
    assert deg(res["ekf_rw"].q, rec.q_ref)[45 * rate:].max() <= 3.0


def test_return_state_gives_bias_and_flags(paper):
    rec = paper
    kw = dict(t=rec.t, mag_ref=rec.meta["mag_ref_ned"], frame=rec.frame, return_state=True)
    rw = strapdown.estimate(rec.gyr, rec.acc, rec.mag, filter="ekf_rw", **kw)
    assert rw.q.shape == (len(rec.t), 4) and rw.bias.shape == (len(rec.t), 3)
    assert rw.flags.dtype == np.uint8 and rw.params["gap_noise"] == 1.0
    ekf = strapdown.estimate(rec.gyr, rec.acc, rec.mag, filter="ekf", **kw)
    assert ekf.bias is None and "bias_rw" not in ekf.params
    q = strapdown.estimate(rec.gyr, rec.acc, rec.mag, filter="ekf", **{**kw, "return_state": False})
    np.testing.assert_array_equal(q, ekf.q)
    with pytest.raises(InputError, match="unknown flag"):
        ekf.flag("nope")


def test_default_filter_is_the_recommended_one():
    import inspect
    assert inspect.signature(strapdown.estimate).parameters["filter"].default == "mekf"
    assert inspect.signature(strapdown.estimate).parameters["mag"].default is None


@pytest.mark.parametrize("filt, kw, valid", [
    ("ekf", {"meas_vr": [1, 1, 1, 1]}, "gyr_noise, meas_var, p0, gap_noise"),
    ("ekf_rw", {"lattency": 5}, "p0_bias"),
    ("triad", {"p00": 1}, "none"),
    ("gyro", {"q00": None}, "q0"),
    ("mekf", {"lattency": 5}, "valid: "),
])
def test_unknown_parameter_names_are_errors(paper, filt, kw, valid):
    with pytest.raises(InputError, match="unknown parameter") as e:
        strapdown.estimate(paper.gyr, paper.acc, paper.mag, t=paper.t, filter=filt, **kw)
    assert valid in str(e.value) and "\n" not in str(e.value)


def test_parameters_of_another_filter_are_ignored(paper):
    """One parameter set for every filter (the Allan analysis gives gyr_noise,
    bias_rw, meas_var): ekf ignores bias_rw and p0_bias, as mekf ignores meas_var."""
    kw = dict(t=paper.t, mag_ref=paper.meta["mag_ref_ned"], frame=paper.frame, filter="ekf")
    q = strapdown.estimate(paper.gyr, paper.acc, paper.mag, bias_rw=[1, 1, 1], p0_bias=5.0, **kw)
    np.testing.assert_array_equal(q, strapdown.estimate(paper.gyr, paper.acc, paper.mag, **kw))


@pytest.mark.parametrize("kw, msg", [
    ({"meas_var": [0, 0, 0, 0]}, "meas_var must be finite and > 0"),
    ({"meas_var": [1e-2, 1e-2, -1, 1e-2]}, "meas_var"),
    ({"p0": -0.01}, "p0 must be finite and > 0"),
    ({"p0_bias": 0.0}, "p0_bias"),
    ({"gap_noise": -1.0}, "gap_noise must be finite and >= 0"),
    ({"gyr_noise": [1e-4, 1e-4]}, "gyr_noise needs 3"),
])
def test_bad_parameter_values_are_one_line_errors(paper, kw, msg):
    with pytest.raises(ValueError, match=msg) as e:
        strapdown.estimate(paper.gyr, paper.acc, paper.mag, t=paper.t, filter="ekf_rw", **kw)
    assert "\n" not in str(e.value)


def test_infinite_meas_var_ignores_a_component(paper):
    q = strapdown.estimate(paper.gyr, paper.acc, paper.mag, t=paper.t, filter="ekf",
                           mag_ref=paper.meta["mag_ref_ned"], frame=paper.frame,
                           meas_var=[1e-2, 1e-2, 1e-2, np.inf])
    assert np.isfinite(q).all()
