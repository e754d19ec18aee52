"""BROAD metrics against hand-computed cases; evaluation end to end on real and simulated data."""
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strapdown.analysis import evaluate as E
from strapdown import pipeline
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.recording import Recording, write_csv

D = math.radians


def qaxis(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return np.r_[math.cos(angle / 2), math.sin(angle / 2) * a]


def _random_q(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _ang(q_est, q_ref):
    return {k: np.degrees(v) for k, v in E.error_angles(q_est, q_ref).items()}


def test_identity_is_zero():
    q = _random_q(50)
    a = _ang(q, q)
    for v in a.values():
        np.testing.assert_allclose(v, 0, atol=1e-5)


@pytest.mark.parametrize("deg", [1.0, 30.0, 90.0, 170.0])
def test_earth_frame_heading_error(deg):
    # the estimate is the truth turned about the earth's vertical: pure heading error
    q_ref = _random_q(20, 1)
    q_est = E.quat_mul(qaxis([0, 0, 1], D(deg)), q_ref)
    a = _ang(q_est, q_ref)
    np.testing.assert_allclose(a["total"], deg, atol=1e-6)
    np.testing.assert_allclose(a["heading"], deg, atol=1e-6)
    np.testing.assert_allclose(a["inclination"], 0, atol=1e-5)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [1, -1, 0]])
def test_earth_frame_tilt_error(axis):
    q_ref = _random_q(20, 2)
    q_est = E.quat_mul(qaxis(axis, D(25.0)), q_ref)
    a = _ang(q_est, q_ref)
    np.testing.assert_allclose(a["total"], 25.0, atol=1e-6)
    np.testing.assert_allclose(a["heading"], 0, atol=1e-5)
    np.testing.assert_allclose(a["inclination"], 25.0, atol=1e-6)


def test_combined_hand_computed():
    # q_err = Rz(90) * Rx(90): w = cos45 cos45 = 1/2 -> total = 2 acos(1/2) = 120 deg,
    # heading 2 atan(|z/w|) = 90, inclination 2 acos(sqrt(w^2 + z^2)) = 2 acos(cos45) = 90
    q_err = E.quat_mul(qaxis([0, 0, 1], D(90)), qaxis([1, 0, 0], D(90)))
    np.testing.assert_allclose(q_err, [0.5, 0.5, 0.5, 0.5], atol=1e-12)
    a = _ang(q_err[None, :], np.array([[1.0, 0, 0, 0]]))
    assert a["total"][0] == pytest.approx(120.0)
    assert a["heading"][0] == pytest.approx(90.0)
    assert a["inclination"][0] == pytest.approx(90.0)


def test_body_frame_yaw_becomes_tilt_in_the_earth_frame():
    # truth rolled 90 deg; estimate off by a rotation about the *body* z axis, which now
    # lies horizontal: in the earth frame that is a tilt error, not a heading error
    q_ref = qaxis([1, 0, 0], D(90))[None, :]
    q_est = E.quat_mul(q_ref, qaxis([0, 0, 1], D(10))[None, :])
    a = _ang(q_est, q_ref)
    assert a["heading"][0] == pytest.approx(0, abs=1e-6)
    assert a["inclination"][0] == pytest.approx(10.0)


@settings(max_examples=60, deadline=None)
@given(a=st.floats(-179, 179), b=st.floats(0, 179), phi=st.floats(0, 360), tilt_first=st.booleans())
def test_heading_tilt_decomposition(a, b, phi, tilt_first):
    # q_err = Rz(a) * Rh(b), h horizontal (either order): w = cos(a/2)cos(b/2), z = sin(a/2)cos(b/2)
    # so heading = |a| and inclination = b exactly, total = 2 acos(cos(a/2) cos(b/2))
    h = [math.cos(D(phi)), math.sin(D(phi)), 0.0]
    rz, rh = qaxis([0, 0, 1], D(a)), qaxis(h, D(b))
    q_err = E.quat_mul(rh, rz) if tilt_first else E.quat_mul(rz, rh)
    q_ref = _random_q(1, int(phi))
    r = _ang(E.quat_mul(q_err[None, :], q_ref), q_ref)
    assert r["heading"][0] == pytest.approx(abs(a), abs=1e-4)
    assert r["inclination"][0] == pytest.approx(b, abs=1e-4)
    assert r["total"][0] == pytest.approx(
        math.degrees(2 * math.acos(abs(math.cos(D(a) / 2) * math.cos(D(b) / 2)))), abs=1e-4)


def test_sign_and_scale_invariance():
    q_ref = _random_q(30, 3)
    q_est = E.quat_mul(qaxis([0.3, -0.2, 1], D(12)), q_ref)
    a, b = _ang(q_est, q_ref), _ang(-2.5 * q_est, q_ref)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], atol=1e-6)


def test_rmse_movement_and_nan():
    q_ref = np.tile([1.0, 0, 0, 0], (6, 1))
    deg = [3, 4, 100, 100, 5, 7]
    q_est = np.array([qaxis([0, 0, 1], D(d)) for d in deg])
    q_ref[5] = np.nan            # reference lost
    movement = np.array([1, 1, 0, 0, 1, 1], bool)
    r = E.rmse(q_est, q_ref, movement)
    assert r["total_rmse_deg"] == pytest.approx(math.sqrt((9 + 16 + 25) / 3))
    assert r["heading_rmse_deg"] == pytest.approx(r["total_rmse_deg"])
    assert r["inclination_rmse_deg"] == pytest.approx(0, abs=1e-5)
    assert r["samples"] == 3 and r["nan_skipped"] == 1
    assert E.rmse(q_est[:2], q_ref[:2])["total_rmse_deg"] == pytest.approx(math.sqrt(12.5))
    with pytest.raises(InputError, match="movement mask"):
        E.rmse(q_est, q_ref, movement[:3])


def test_enu_to_ned_constant():
    v = np.array([0.0, 1.0, 0.0, 0.0])   # east, as a pure quaternion in ENU
    out = E.quat_mul(E.quat_mul(E.Q_NED_FROM_ENU, v), E.quat_conj(E.Q_NED_FROM_ENU))
    np.testing.assert_allclose(out, [0, 0, 1, 0], atol=1e-12)   # east in NED
    up = E.quat_mul(E.quat_mul(E.Q_NED_FROM_ENU, [0, 0, 0, 1.0]), E.quat_conj(E.Q_NED_FROM_ENU))
    np.testing.assert_allclose(up, [0, 0, 0, -1], atol=1e-12)   # up = -down


def test_broad_trial_with_baselines(broad_dir):
    import strapdown.io as sio
    rec = sio.load(broad_dir / "01_undisturbed_slow_rotation_A.mat")
    res, _, _ = pipeline.evaluate_trial(rec)
    assert {"ekf", "ekf_rw", "vqf", "imufusion"} <= set(res)
    for r in res.values():
        assert np.isfinite([r["total_rmse_deg"], r["heading_rmse_deg"], r["inclination_rmse_deg"]]).all()
        assert r["samples"] == int((rec.movement & np.isfinite(rec.q_ref).all(1)).sum())
    # the published filters on an undisturbed slow trial: a few degrees
    assert res["vqf"]["total_rmse_deg"] < 3.0
    assert res["imufusion"]["total_rmse_deg"] < 5.0
    assert res["ekf_rw"]["total_rmse_deg"] < 10.0


MAG_NED = [18.6, 0.0, 46.5]  # no declination: magnetometer-north filters can match true north


def _sim_csv(tmp_path, frame="ned", mag_ref=MAG_NED):
    from strapdown.sensors import simulate
    rec = simulate("random", rate=100.0, duration=20, seed=3, frame=frame, mag_ref=mag_ref)
    p = tmp_path / "sim.csv"
    write_csv(rec, p)
    if frame == "enu":
        p.write_text("# frame: enu\n" + p.read_text())
    return p


@pytest.mark.parametrize("frame", ["ned", "enu"])
def test_any_data_with_truth_and_baseline_frames(tmp_path, frame):
    import strapdown.io as sio
    rec = sio.load(_sim_csv(tmp_path, frame))
    assert rec.frame == frame and rec.movement is None
    ev = pipeline.evaluate([("sim", rec)], filters=["ekf_rw"])
    # a NED/ENU mix-up would show as ~180 deg; everything here is within a few degrees
    for m in ev.methods:
        assert ev.mean[m]["total_rmse_deg"] < 8.0, (m, ev.mean[m])


@pytest.mark.parametrize("frame", ["ned", "enu"])
def test_declination_turn_of_baselines(frame):
    # a frame whose x (NED) / y (ENU) axis is magnetic north, turned to true north
    ref = [17.0, -6.5, 46.5]
    dec = math.atan2(ref[1], ref[0])
    north = np.array([0, 1.0, 0, 0]) if frame == "ned" else np.array([0, 0, 1.0, 0])
    q = E.to_true_north(np.array([[1.0, 0, 0, 0]]), ref, frame)
    v = E.quat_mul(E.quat_mul(q, north[None, :]), E.quat_conj(q))[0, 1:]
    want = [math.cos(dec), math.sin(dec), 0] if frame == "ned" else [math.sin(dec), math.cos(dec), 0]
    np.testing.assert_allclose(v, want, atol=1e-12)


def test_declination_needs_the_reference(tmp_path):
    # with declination, heading from magnetic north is off by it unless the field is known:
    # given, or from the log's header (the simulated log has one), as `strapdown evaluate`
    import strapdown.io as sio
    ref = [17.0, -6.5, 46.5]
    rec = sio.load(_sim_csv(tmp_path, mag_ref=ref))
    assert rec.meta["mag_ref_ned"] == pytest.approx(ref)
    dec = math.degrees(math.atan2(6.5, 17.0))
    header = pipeline.evaluate([("s", rec)], filters=["ekf_rw"]).mean
    told = pipeline.evaluate([("s", rec)], pipeline.Setup(mag_ref=ref), filters=["ekf_rw"]).mean
    rec.meta.pop("mag_ref_ned")
    bare = pipeline.evaluate([("s", rec)], filters=["ekf_rw"]).mean
    for m in bare:  # ours and the baselines alike
        assert bare[m]["heading_rmse_deg"] == pytest.approx(dec, abs=3.0), m
        assert told[m]["heading_rmse_deg"] < 3.0, m
        assert header[m]["heading_rmse_deg"] == told[m]["heading_rmse_deg"], m


def test_cli_json_and_errors(tmp_path, capsys):
    p = _sim_csv(tmp_path)
    # BROAD-style trials.json next to the trial: group means appear
    (tmp_path / "trials.json").write_text(json.dumps(
        {"trials": {"sim": {"groups": ["all_trials", "undisturbed", "slow"]}}}))
    out = tmp_path / "ev.json"
    assert main(["evaluate", str(p), str(p), "--filter", "ekf", "--filter", "triad", "--no-baselines",
                 "--json", str(out), "--plot", str(tmp_path / "e.png")]) == 0
    d = json.loads(out.read_text())
    assert d["methods"] == ["ekf", "triad"] and list(d["trials"]) == ["sim"]
    assert set(d["groups"]) == {"undisturbed", "slow"}
    assert d["groups"]["slow"]["ekf"]["total_rmse_deg"] == pytest.approx(d["mean"]["ekf"]["total_rmse_deg"])
    assert d["mean"]["ekf"]["trials"] == 1 and d["mean"]["ekf"]["total_rmse_deg"] < 8
    assert (tmp_path / "e.png").stat().st_size > 1000
    assert "mean over" in capsys.readouterr().out
    # no reference quaternion: one line, exit 2
    n = 100
    write_csv(Recording(np.arange(n) / 100, np.zeros((n, 3)), np.tile([0, 0, -9.81], (n, 1)),
                        np.tile([20, 0, 40.0], (n, 1))), tmp_path / "noq.csv")
    assert main(["evaluate", str(tmp_path / "noq.csv"), "--no-baselines"]) == 2
    err = capsys.readouterr().err
    assert "no reference quaternion" in err and err.count("\n") == 1
    assert main(["evaluate", str(p), "--baseline", "madgwick"]) == 2
    assert "unknown baseline" in capsys.readouterr().err


def test_cli_six_axis_log_says_heading_is_gyro_only(tmp_path, capsys):
    """A log with truth but no magnetometer columns: evaluated (ours and the
    baselines, VQF 6D), said to be gyro-only in heading, inclination small."""
    p = _sim_csv(tmp_path)
    lines = [ln for ln in p.read_text().splitlines() if not ln.startswith('#')]
    cols = lines[0].split(",")
    keep = [i for i, c in enumerate(cols) if not c.startswith("mag_")]
    six = tmp_path / "six.csv"
    six.write_text("\n".join(",".join(r.split(",")[i] for i in keep) for r in lines) + "\n")
    out = tmp_path / "ev.json"
    args = ["evaluate", str(six), "--filter", "ekf_rw", "--json", str(out)]
    if "vqf" not in E.available_baselines():
        args.append("--no-baselines")
    assert main(args) == 0
    cap = capsys.readouterr()
    assert "heading is gyro-only" in cap.err and "without a magnetometer" in cap.out
    d = json.loads(out.read_text())
    assert d["meta"]["heading_gyro_only"] == ["six"]
    for m in d["methods"]:
        assert d["mean"][m]["inclination_rmse_deg"] < 2.0, m


def test_cli_and_library_are_one_evaluation(tmp_path, capsys):
    """`strapdown evaluate` and strapdown.pipeline.evaluate give the same figures, with the
    reference field from the log's header in both."""
    import strapdown.io as sio
    ref = [17.0, -6.5, 46.5]
    p = _sim_csv(tmp_path, mag_ref=ref)
    out = tmp_path / "ev.json"
    assert main(["evaluate", str(p), "--filter", "ekf_rw", "--filter", "mekf", "--json", str(out)]) == 0
    assert "from the log header" in capsys.readouterr().err
    cli = json.loads(out.read_text())["mean"]
    lib = pipeline.evaluate([("sim", sio.load(p))], filters=["ekf_rw", "mekf"]).mean
    assert set(cli) == set(lib)
    for m in lib:
        assert cli[m]["total_rmse_deg"] == pytest.approx(lib[m]["total_rmse_deg"], rel=1e-12), m


def test_reference_choice_order_and_place_errors(tmp_path, capsys):
    import strapdown.io as sio
    from strapdown.cli.messages import render
    rec = sio.load(_sim_csv(tmp_path, mag_ref=[17.0, -6.5, 46.5]))
    given, src = pipeline.reference_choice(pipeline.Setup(mag_ref=[1.0, 2.0, 3.0]), rec)
    assert src == "given" and list(given) == [1.0, 2.0, 3.0]
    place, src = pipeline.reference_choice(pipeline.Setup(lat=52.5, lon=13.4, date="2026-06-01"), rec)
    assert "at the given place" in src and 45 < np.linalg.norm(place) < 55
    header, src = pipeline.reference_choice(pipeline.Setup(), rec)
    assert src == "from the log header" and list(header) == [17.0, -6.5, 46.5]
    rec.meta.pop("mag_ref_ned")
    assert pipeline.reference_choice(pipeline.Setup(), rec)[0] is None
    with pytest.raises(InputError) as e:
        pipeline.reference_choice(pipeline.Setup(lat=52.5))
    assert str(e.value) == "a place needs both lat and lon: give lon=DEG"
    assert render(e.value) == "a place needs both lat and lon: give --lon DEG"
    assert main(["evaluate", str(tmp_path / "sim.csv"), "--lat", "52", "--no-baselines"]) == 2
    assert capsys.readouterr().err.strip().endswith("give --lon DEG")
