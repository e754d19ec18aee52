"""The nanobind binding of the C core (strapdown._core64 / _core32): TRIAD
exact on noise-free data generated with scipy, filter outputs and flags,
float32 vs float64, and bad shapes rejected with ValueError."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from strapdown import _core32, _core64

G = 9.80665
ACC_REF = np.array([0.0, 0.0, -1.0])  # NED specific-force direction at rest
MAG_REF = np.array([19.5, -1.2, 45.0])  # µT, NED
CORES = {"float64": (_core64, np.float64), "float32": (_core32, np.float32)}


def f(core, x):
    return np.ascontiguousarray(x, dtype=CORES[core][1])


def quat_angle(a, b):
    """Angle (rad) between attitudes, sign-blind, per row."""
    a = np.atleast_2d(a).astype(np.float64)
    b = np.atleast_2d(b).astype(np.float64)
    d = np.minimum(np.linalg.norm(a - b, axis=1), np.linalg.norm(a + b, axis=1))
    return 4 * np.arcsin(np.clip(d / 2, 0, 1))


def wxyz(r: Rotation):
    return np.roll(r.as_quat(), 1, axis=-1)


def noise_free(r: Rotation, mag_ref=MAG_REF):
    """NED: acc_body = R^T [0, 0, -g], mag_body = R^T m_ref."""
    return r.inv().apply([0.0, 0.0, -G]), r.inv().apply(mag_ref)


@pytest.mark.parametrize("core", CORES)
@pytest.mark.parametrize("method", [0, 1])
def test_triad_exact_on_noise_free_vectors(core, method):
    c, _ = CORES[core]
    r = Rotation.random(5000, random_state=np.random.default_rng(11))
    acc, mag = noise_free(r)
    q, flags = c.triad(f(core, acc), f(core, mag), f(core, ACC_REF), f(core, MAG_REF), method)
    assert q.dtype == CORES[core][1] and q.shape == (5000, 4) and flags.dtype == np.uint8
    assert not flags.any()
    err = quat_angle(q, wxyz(r))
    assert err.max() < (1e-9 if core == "float64" else 1e-5), err.max()


@settings(max_examples=200, deadline=None)
@given(
    quat=st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1),
    dip=st.floats(-1.4, 1.4),
    method=st.sampled_from([0, 1]),
)
def test_triad_one_exact_any_attitude_and_dip(quat, dip, method):
    r = Rotation.from_quat(np.array(quat) / np.linalg.norm(quat))
    mref = 50.0 * np.array([np.cos(dip), 0.0, np.sin(dip)])
    acc, mag = noise_free(r, mref)
    q, st_ = _core64.triad_one(acc, mag, ACC_REF, mref, method)
    assert st_ == 0
    assert quat_angle(q, wxyz(r))[0] < 1e-9


@pytest.mark.parametrize(
    "acc, mag",
    [
        ([0, 0, -9.8], [0, 0, -20]),  # parallel
        ([0, 0, -9.8], [0, 0, 20]),  # antiparallel
        ([0, 0, 0], [20, 0, 45]),  # zero acc
        ([0, 0, -9.8], [0, 0, 0]),  # zero mag
        ([np.nan, 0, -9.8], [20, 0, 45]),
        ([0, 0, -9.8], [20, np.inf, 45]),
    ],
)
def test_triad_one_degenerate_reports_status(acc, mag):
    q, st_ = _core64.triad_one(np.array(acc, float), np.array(mag, float), ACC_REF, MAG_REF, 0)
    assert st_ != 0
    np.testing.assert_array_equal(q, [1, 0, 0, 0])  # untouched identity, not NaN


def sim(n=3000, rate=100.0, bias=(0.0, 0.0, 0.0), seed=5):
    """Smooth rotation (truth) and noisy NED sensors: gyro, acc, mag."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    w = np.stack([0.5 * np.sin(0.7 * t), 0.4 * np.sin(0.5 * t + 1), 0.6 * np.cos(0.3 * t)], axis=1)
    steps = Rotation.from_rotvec(w[1:] / rate)
    rots = [Rotation.identity()]
    for s in steps:  # body rates compose on the right
        rots.append(rots[-1] * s)
    truth = Rotation.concatenate(rots)
    acc, mag = noise_free(truth)
    gyr = np.vstack([w[1:], w[-1:]]) + np.array(bias) + 0.003 * rng.standard_normal((n, 3))
    acc = acc + 0.05 * rng.standard_normal((n, 3))
    mag = mag + 0.5 * rng.standard_normal((n, 3))
    return t, gyr, acc, mag, wxyz(truth)


def run(core, name, t, gyr, acc, mag):
    c, _ = CORES[core]
    a = [f(core, x) for x in (t, gyr, acc, mag)]
    ref = (f(core, ACC_REF), f(core, MAG_REF), 0)
    if name == "triad":
        return c.triad(a[2], a[3], *ref)
    if name == "gyro":
        return c.gyro(*a, *ref, None)
    return kf(core, name, *a, *ref)


def kf(core, name, t, gyr, acc, mag, acc_ref, mag_ref, method, **over):
    """The paper's two EKFs through their one entry point: (q, flags) for
    ekf, (q, bias, flags) for ekf_rw (as the batch loops return them)."""
    c, _ = CORES[core]
    p = {**c.kf_default_params(), **over}
    q, bias, flags = c.kf(4 if name == "ekf" else 7, t, gyr, acc, mag, acc_ref, mag_ref, method,
                          f(core, p["gyr_noise"]), f(core, p["bias_rw"]), f(core, p["meas_var"]),
                          p["p0"], p["p0_bias"], p["gap_noise"])
    return (q, flags) if name == "ekf" else (q, bias, flags)


@pytest.mark.parametrize("name", ["triad", "gyro", "ekf", "ekf_rw"])
def test_filters_shapes_and_unit_norm(name):
    t, gyr, acc, mag, truth = sim()
    out = run("float64", name, t, gyr, acc, mag)
    q, flags = out[0], out[-1]
    assert q.shape == (len(t), 4) and flags.shape == (len(t),) and flags.dtype == np.uint8
    assert not flags.any()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    if name == "ekf_rw":
        assert out[1].shape == (len(t), 3)
    err = quat_angle(q, truth)
    # TRIAD alone: the noise straight through (rms ~0.03 rad, 4-sigma tails)
    assert err.max() < (0.15 if name == "triad" else 0.05), (name, err.max())


def test_ekfs_beat_triad_and_ekf_rw_beats_ekf_with_bias():
    t, gyr, acc, mag, truth = sim(n=20000, bias=(0.02, -0.015, 0.01))
    rms = {}
    for name in ("triad", "ekf", "ekf_rw"):
        q = run("float64", name, t, gyr, acc, mag)[0]
        rms[name] = np.sqrt(np.mean(quat_angle(q[5000:], truth[5000:]) ** 2))
    assert rms["ekf_rw"] < rms["ekf"], rms
    assert rms["ekf_rw"] < 0.5 * rms["triad"], rms
    bias = run("float64", "ekf_rw", t, gyr, acc, mag)[1]
    np.testing.assert_allclose(bias[-1], [0.02, -0.015, 0.01], atol=2e-3)


@pytest.mark.parametrize("name", ["triad", "gyro", "ekf", "ekf_rw"])
def test_float32_agrees_with_float64(name):
    t, gyr, acc, mag, truth = sim()
    q64 = run("float64", name, t, gyr, acc, mag)[0]
    q32 = run("float32", name, t, gyr, acc, mag)[0]
    assert q32.dtype == np.float32
    # 30 s of integration: float32 round-off accumulates a little (measured
    # 6e-7 rad for TRIAD, 4e-6 rad for the integrating filters)
    err = quat_angle(q32, q64)
    assert err.max() < (1e-5 if name == "triad" else 2e-5), err.max()


def test_unusable_samples_are_flagged_never_nan():
    t, gyr, acc, mag, _ = sim(n=200)
    acc[0] = np.nan  # no attitude yet
    acc[50] = np.nan  # prediction only
    mag[60] = 0.0  # tilt from gravity alone
    gyr[70, 1] = np.nan  # attitude held
    t[80] = t[79]  # dt = 0
    c = _core64
    for name in ("triad", "gyro", "ekf", "ekf_rw"):
        out = run("float64", name, t, gyr, acc, mag)
        q, flags = out[0], out[-1]
        assert flags[0] & c.FLAG_NOT_INIT and np.isnan(q[0]).all(), name
        assert np.isfinite(q[1:]).all(), name
        if name != "gyro":
            assert flags[50] & c.FLAG_NO_MEAS and flags[60] == c.FLAG_NO_MAG, name
        if name in ("gyro", "ekf", "ekf_rw"):
            assert flags[70] & c.FLAG_BAD_GYRO, name
            assert flags[80] & c.FLAG_BAD_DT, name
        assert not flags[100:].any(), name


def test_empty_input():
    z3 = np.zeros((0, 3))
    q, flags = _core64.triad(z3, z3, ACC_REF, MAG_REF, 0)
    assert q.shape == (0, 4) and flags.shape == (0,)
    q, bias, flags = run("float64", "ekf_rw", np.zeros(0), z3, z3, z3)
    assert q.shape == (0, 4) and bias.shape == (0, 3)


def test_default_params_are_the_papers():
    p = _core64.kf_default_params()
    np.testing.assert_allclose(p["meas_var"], [1e-2] * 4)
    # Table 2 per-sample white noise at 50 Hz, as a density
    np.testing.assert_allclose(p["gyr_noise"], np.array([1.121e-3, 1.046e-3, 9.539e-4]) / np.sqrt(50))
    np.testing.assert_allclose(p["bias_rw"], np.array([3.873e-5, 8.669e-5, 1.019e-5]) * np.sqrt(50))
    assert set(p) == {"gyr_noise", "bias_rw", "meas_var", "p0", "p0_bias", "gap_noise"}


def test_bad_shapes_raise_value_error():
    t, gyr, acc, mag, _ = sim(n=20)
    c = _core64
    with pytest.raises(ValueError):
        c.triad(acc[:, :2].copy(), mag, ACC_REF, MAG_REF, 0)
    with pytest.raises(ValueError):
        c.triad(acc, mag[:10].copy(), ACC_REF, MAG_REF, 0)
    with pytest.raises(ValueError):
        c.triad(acc, mag, ACC_REF[:2].copy(), MAG_REF, 0)
    with pytest.raises(ValueError):
        run("float64", "ekf", t[:-1].copy(), gyr, acc, mag)
    with pytest.raises(ValueError):
        run("float64", "ekf_rw", t, np.zeros((20, 4)), acc, mag)
    with pytest.raises(ValueError):
        c.quat_to_dcm(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        c.dcm_to_quat(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        c.quat_mul(np.zeros((3, 4)), np.zeros((2, 4)))
    with pytest.raises(ValueError):
        c.kin_step(np.zeros((3, 4)), np.zeros((3, 3)), np.zeros(2))
    with pytest.raises(ValueError):
        kf("float64", "ekf", t, gyr, acc, mag, ACC_REF, MAG_REF, 0, gyr_noise=np.zeros(2))
    # values the C init refuses (SD_ERR_ARG): a ValueError, nothing run
    for bad in ({"meas_var": np.zeros(4)}, {"p0": -0.01}, {"gap_noise": -1.0}):
        with pytest.raises(ValueError, match="out of range"):
            kf("float64", "ekf_rw", t, gyr, acc, mag, ACC_REF, MAG_REF, 0, **bad)
    # reference vectors that give no attitude, and an unknown TRIAD method
    with pytest.raises(ValueError):
        c.triad(acc, mag, ACC_REF, np.array([0.0, 0, -5]), 0)
    with pytest.raises(ValueError):
        c.triad(acc, mag, ACC_REF, np.zeros(3), 0)
    with pytest.raises(ValueError):
        c.triad(acc, mag, ACC_REF, MAG_REF, 2)


def test_other_dtype_or_layout_is_converted_not_misread():
    """nanobind copies arrays of another dtype or memory layout into the
    module's C-contiguous type: same numbers as typed input."""
    _, _, acc, mag, _ = sim(n=20)
    ref = _core64.triad(acc, mag, ACC_REF, MAG_REF, 0)[0]
    for a in (acc.astype(np.float32).astype(np.float64), np.asfortranarray(acc), acc[:, [0, 1, 2]]):
        np.testing.assert_array_equal(_core64.triad(a, mag, ACC_REF, MAG_REF, 0)[0],
                                      _core64.triad(np.ascontiguousarray(a), mag, ACC_REF, MAG_REF, 0)[0])
    np.testing.assert_array_equal(_core64.triad(np.asfortranarray(acc), mag, ACC_REF, MAG_REF, 0)[0], ref)
    q32 = _core32.triad(acc, mag, ACC_REF, MAG_REF, 0)[0]  # float64 in, converted
    assert q32.dtype == np.float32 and quat_angle(q32, ref).max() < 1e-5
    # strided view (every other row): converted, not read with the wrong stride
    np.testing.assert_array_equal(_core64.triad(acc[::2], mag[::2], ACC_REF, MAG_REF, 0)[0], ref[::2])


def test_wrong_ndim_is_rejected():
    """A 1-D array where (N, 3) is expected is refused by nanobind's type
    check (TypeError, before the C++ body) - never reinterpreted."""
    _, _, acc, mag, _ = sim(n=20)
    with pytest.raises((TypeError, ValueError)):
        _core64.triad(acc.ravel(), mag, ACC_REF, MAG_REF, 0)
    with pytest.raises((TypeError, ValueError)):
        _core64.triad(acc, mag, ACC_REF.reshape(1, 3), MAG_REF, 0)
