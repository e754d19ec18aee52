"""The mekf wrapper: unknown parameter names and out-of-range values are one-line
InputErrors naming the valid ones; other filters' keys are ignored; no magnetometer
(None or all NaN) gives a 6D estimate, flagged, never NaN."""
import numpy as np
import pytest

import strapdown.attitude.mekf  # noqa: F401  (registers mekf)
from strapdown import attitude
from strapdown.attitude import core
from strapdown.attitude.estimate import Inputs
from strapdown.errors import InputError

SD_FLAG_NO_MAG = 0x20


def _level(n=500, rate=100.0):
    t = np.arange(n) / rate
    gyr = np.zeros((n, 3)) + 1e-3 * np.random.default_rng(1).normal(size=(n, 3))
    acc = np.tile([0.5, 0.0, -9.8], (n, 1))  # NED, tilted ~3 deg about y
    mag = np.tile([20.0, 0.0, 45.0], (n, 1))
    return t, gyr, acc, mag


def _inputs(t, gyr, acc, mag, mag_ref=(20.0, 0.0, 45.0)):
    a = lambda x: None if x is None else np.ascontiguousarray(x, float)  # noqa: E731
    return Inputs(a(t), a(gyr), a(acc), a(mag), np.array([0, 0, -9.81]), a(mag_ref), 0, "float64")


def run(inp, **params):
    r = attitude.run(inp, ["mekf"], {"mekf": params})["mekf"]
    return {"q": r.q, "flags": r.flags, **r.extra}


def test_unknown_parameter_lists_valid_ones():
    with pytest.raises(InputError, match=r"mekf: unknown parameter gyro_noise \(valid: .*gyr_noise"):
        run(_inputs(*_level()), gyro_noise=1e-4)


def test_other_filters_keys_and_none_are_ignored():
    out = run(_inputs(*_level()), meas_var=[1e-2] * 4, p0=1.0, q0="zero", latency=None)
    assert np.isfinite(out["q"]).all()


@pytest.mark.parametrize("name,value", [("gyr_noise", -1.0), ("acc_lp_tau", 0.0),
                                        ("sample_delay", 2.0), ("mag_gate", float("nan")),
                                        ("drift_time", -1.0)])
def test_out_of_range_value_is_an_input_error(name, value):
    with pytest.raises(InputError, match="out of its range"):
        run(_inputs(*_level()), **{name: value})


@pytest.mark.parametrize("mag_kind", ["none", "nan"])
def test_no_magnetometer_is_6d(mag_kind):
    t, gyr, acc, mag = _level()
    m = None if mag_kind == "none" else np.full_like(mag, np.nan)
    out = run(_inputs(t, gyr, acc, m, mag_ref=(np.nan,) * 3))
    q = np.asarray(out["q"])
    assert np.isfinite(q).all()
    assert (np.asarray(out["flags"]) & SD_FLAG_NO_MAG).all()
    # tilt from gravity: the body x axis points 3 deg down... roll 0, pitch atan(0.5/9.8)
    pitch = np.degrees(np.asarray(core.core("float64").quat_to_euler(np.ascontiguousarray(q)))[-1, 1])
    assert abs(abs(pitch) - np.degrees(np.arctan2(0.5, 9.8))) < 0.2


def test_6d_and_9d_agree_on_tilt():
    t, gyr, acc, mag = _level()
    q9 = np.asarray(run(_inputs(t, gyr, acc, mag))["q"])
    q6 = np.asarray(run(_inputs(t, gyr, acc, None))["q"])
    e = core.core("float64").quat_to_euler(np.ascontiguousarray(q9))
    e6 = core.core("float64").quat_to_euler(np.ascontiguousarray(q6))
    assert np.allclose(np.asarray(e)[-1, :2], np.asarray(e6)[-1, :2], atol=1e-3)


@pytest.mark.parametrize("name", ["mekf", "ekf", "ekf_rw", "gyro"])
def test_every_runner_checks_names(name):
    """attitude.run (what the pipeline and streaming call, not only estimate()) refuses a
    misspelled parameter for every filter; dropping the check there lets `lattency` through."""
    with pytest.raises(InputError, match=f"{name}: unknown parameter lattency"):
        attitude.run(_inputs(*_level()), [name], {name: {"lattency": 5e-3}})
