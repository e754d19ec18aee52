"""strapdown simulate: trajectories, truth consistency with the C kinematics,
sensor-model statistics, noise files and the command line."""
import json
import math
import subprocess
import sys
from pathlib import Path

import allantools
import numpy as np
import pytest

from strapdown import _core64 as core
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.recording import SENSOR_COLUMNS, TRUTH_COLUMNS
from strapdown.sensors import (PAPER_MAG_REF_NED, SensorModel, SensorSet, paper_sensors,
                               parse_duration, sensors_from_noise, simulate)
from strapdown.sensors import sensor_models as sm
from strapdown import quat

G = 9.80665
REPO = Path(__file__).resolve().parents[2]


def angle_between(qa, qb):
    """Rotation angle of qa* (x) qb, accurate near zero (no arccos)."""
    return quat.angle(qa, qb)


def only(**kw):
    """SensorSet with the given gyro model and ideal acc/mag."""
    return SensorSet(gyr=SensorModel(**kw))


def rel(a, b):
    return np.abs(np.asarray(a) / np.asarray(b) - 1.0)


# ---------------------------------------------------------------- shapes, basics
def test_shapes_frame_meta():
    r = simulate("paper", rate=40.0, seed=3)
    n = 60 * 40
    assert len(r) == n
    for a in (r.gyr, r.acc, r.mag):
        assert a.shape == (n, 3) and np.all(np.isfinite(a))
    assert r.q_ref.shape == (n, 4)
    np.testing.assert_allclose(np.linalg.norm(r.q_ref, axis=1), 1.0, atol=1e-12)
    assert np.all(r.q_ref[:, 0] >= 0)
    assert r.frame == "ned"
    np.testing.assert_allclose(np.diff(r.t), 1 / 40.0)
    assert r.meta["profile"] == "paper" and r.meta["rate"] == 40.0 and r.meta["seed"] == 3
    assert r.meta["sensors"]["source"] == "paper"
    assert r.meta["bias"]["gyr"].shape == (n, 3)


def test_seed_reproducible_and_streams_independent():
    a = simulate("random", rate=50, duration=20, seed=7)
    b = simulate("random", rate=50, duration=20, seed=7)
    c = simulate("random", rate=50, duration=20, seed=8)
    np.testing.assert_array_equal(a.gyr, b.gyr)
    np.testing.assert_array_equal(a.q_ref, b.q_ref)
    assert not np.array_equal(a.gyr, c.gyr)
    # a magnetometer change leaves the gyro draws alone
    d = simulate("random", rate=50, duration=20, seed=7, hard_iron=[5.0, 0.0, 0.0])
    np.testing.assert_array_equal(a.gyr, d.gyr)


def test_duration_count_and_parse():
    assert len(simulate("static", rate=50, duration="90s")) == 4500
    assert parse_duration("4h") == 14400.0
    assert parse_duration("30min") == 1800.0
    assert parse_duration("1h30min") == 5400.0
    assert parse_duration("2.5") == 2.5
    assert parse_duration(12) == 12.0
    for bad in ("", "4x", "h", "-3s", "0", "1.2.3s", "nan"):
        with pytest.raises(InputError):
            parse_duration(bad)


@pytest.mark.parametrize("kw", [dict(rate=0), dict(rate=-5), dict(rate=float("nan")),
                                dict(profile="circle"), dict(frame="ecef"), dict(duration="abc"),
                                dict(duration=0.01), dict(seed=-1), dict(mag_ref=[0, 0, 0]),
                                dict(mag_ref=[1, 2]), dict(noise=3.5), dict(soft_iron=[1, 2, 3]),
                                dict(attitude=[1, 2]), dict(attitude=[0, "x", 0]),
                                dict(profile="random", lin_acc=-1), dict(gyr_bias=[0, float("inf"), 0]),
                                dict(hard_iron="abc")])
def test_bad_arguments_raise_input_error(kw):
    with pytest.raises(InputError):
        simulate(**kw)


# ---------------------------------------------------------------- truth and ideal signals
@pytest.mark.parametrize("profile,frame", [("paper", "ned"), ("random", "enu"), ("random", "ned")])
def test_gyro_integration_reproduces_truth(profile, frame):
    r = simulate(profile, rate=40.0, duration=None if profile == "paper" else 120, noise="none",
                 frame=frame, lin_acc=1.0)
    acc_ref = np.array([0.0, 0.0, -1.0 if frame == "ned" else 1.0])
    q, _ = core.gyro(r.t, r.gyr, r.acc, r.mag, acc_ref, np.array(r.meta["mag_ref"]), 0, r.q_ref[0])
    assert angle_between(r.q_ref, q).max() < 1e-6
    # and step by step with kin_step: sample k maps q_{k-1} to q_k
    q1 = core.kin_step(np.ascontiguousarray(r.q_ref[:-1]), np.ascontiguousarray(r.gyr[1:]),
                       np.diff(r.t))
    assert angle_between(r.q_ref[1:], q1).max() < 1e-9


def test_paper_profile_reaches_targets_at_expected_times():
    r = simulate("paper", rate=40.0, noise="none")
    e = np.degrees(core.quat_to_euler(r.q_ref))         # roll, pitch, yaw

    def at(t):
        return e[int(round(t * 40))]

    np.testing.assert_allclose(at(0.0), [-5.1, -8.2, 6.0], atol=1e-6)      # paper's phi0, theta0, psi0
    np.testing.assert_allclose(at(11.0), [-5.1, -8.2, 90.0], atol=1e-6)    # after the yaw
    np.testing.assert_allclose(at(20.0), [-5.1, 45.0, 90.0], atol=1e-6)    # after the pitch
    np.testing.assert_allclose(at(30.0), [45.0, 45.0, 90.0], atol=1e-6)    # after the roll
    np.testing.assert_allclose(at(38.0), [-5.1, 45.0, 90.0], atol=1e-6)    # roll back
    np.testing.assert_allclose(at(47.0), [-5.1, -8.2, 90.0], atol=1e-6)    # pitch back
    np.testing.assert_allclose(at(59.0), [-5.1, -8.2, 6.0], atol=1e-6)     # yaw back
    # rests between motions: no rotation; motions are smooth (bounded rates)
    rest = (r.t > 0.5) & (r.t < 4.9) | (r.t > 9.1) & (r.t < 13.9) | (r.t > 54.1)
    assert np.abs(r.gyr[rest]).max() < 1e-12
    assert np.abs(r.gyr).max() < math.radians(60)      # 84 deg in 4 s, min-jerk peak 1.875x mean
    assert np.abs(np.diff(r.gyr, axis=0)).max() * 40 < 2.0  # rad/s^2, no jumps


def test_default_duration_and_cut_or_padded():
    assert len(simulate("paper", rate=10)) == 600
    assert len(simulate("paper", rate=10, duration=30)) == 300
    long = simulate("paper", rate=10, duration=90, noise="none")
    assert len(long) == 900 and np.abs(long.gyr[700:]).max() < 1e-12


def test_accelerometer_and_magnetometer_at_rest_ned_enu():
    ned = simulate("static", rate=20, duration=5, noise="none")
    np.testing.assert_allclose(ned.acc, np.tile([0, 0, -G], (100, 1)), atol=1e-12)
    np.testing.assert_allclose(ned.mag[0], PAPER_MAG_REF_NED, atol=1e-12)
    np.testing.assert_allclose(ned.gyr, 0.0, atol=0)
    enu = simulate("static", rate=20, duration=5, noise="none", frame="enu")
    assert enu.frame == "enu"
    np.testing.assert_allclose(enu.acc[0], [0, 0, G], atol=1e-12)
    n, e, d = PAPER_MAG_REF_NED
    np.testing.assert_allclose(enu.mag[0], [e, n, -d], atol=1e-12)
    custom = simulate("static", rate=20, duration=5, noise="none", mag_ref=[20.0, 0.0, 40.0])
    np.testing.assert_allclose(custom.mag[0], [20.0, 0.0, 40.0], atol=1e-12)


def test_wmm_default_matches_pygeomag():
    """The constant was computed once; pygeomag reproduces it (WMM2015v2)."""
    import datetime

    from pygeomag import GeoMag, decimal_year_from_date
    res = GeoMag(coefficients_file="wmm/WMM_2015v2.COF").calculate(
        glat=-23.66, glon=-46.53, alt=0.76, time=decimal_year_from_date(datetime.date(2015, 9, 13)))
    np.testing.assert_allclose(PAPER_MAG_REF_NED, np.array([res.x, res.y, res.z]) / 1000.0, atol=1e-4)


def test_specific_force_follows_attitude_and_translation():
    r = simulate("static", rate=20, duration=2, noise="none", attitude=(0.0, 90.0, 0.0))
    np.testing.assert_allclose(r.acc[0], [G, 0, 0], atol=1e-9)   # nose up: x reads +g (NED)
    rr = simulate("random", rate=50, duration=30, noise="none", lin_acc=2.0)
    assert np.ptp(np.linalg.norm(rr.acc, axis=1)) > 1.0           # translation changes |f|
    r0 = simulate("random", rate=50, duration=30, noise="none")
    np.testing.assert_allclose(np.linalg.norm(r0.acc, axis=1), G, atol=1e-9)
    # random profile visits far-off attitudes on all axes
    e = np.degrees(core.quat_to_euler(r0.q_ref))
    assert np.all(np.ptp(e, axis=0) > 60)


# ---------------------------------------------------------------- sensor-model statistics
def test_white_noise_sigma_from_density():
    n_density = np.array([1e-3, 2e-3, 5e-4])
    rate = 100.0
    r = simulate("static", rate=rate, duration=120, noise=only(white=n_density), seed=1)
    sd = r.gyr.std(axis=0)                                  # 12000 samples: 0.65 % sigma error
    assert np.all(rel(sd, n_density * math.sqrt(rate)) < 0.04)
    assert np.all(np.abs(r.gyr.mean(axis=0)) < 5 * n_density * math.sqrt(rate) / math.sqrt(12000))


def test_random_walk_and_white_allan():
    N, K, rate = 2e-3, 5e-4, 50.0
    r = simulate("static", rate=rate, duration="20min", noise=only(white=[N] * 3, random_walk=[K] * 3),
                 seed=2)
    taus = np.array([0.2, 1.0, 10.0])
    for i in range(3):
        _, ad, err, _ = allantools.oadev(r.gyr[:, i], rate=rate, data_type="freq", taus=taus)
        want = np.sqrt(N ** 2 / taus + K ** 2 * taus / 3)
        assert np.all(rel(ad, want) < 0.12), (ad, want)
    # the random walk's per-sample increment is K / sqrt(rate)
    inc = np.diff(r.meta["bias"]["gyr"], axis=0)
    assert np.all(rel(inc.std(axis=0), K / math.sqrt(rate)) < 0.03)


def test_bias_constant_turn_on_and_gauss_markov():
    r = simulate("static", rate=100, duration=600, seed=4,
                 noise=only(bias=[0.1, -0.2, 0.0], bias_instability=[1e-3] * 3, bias_tau=0.1,
                            bias_model="gm"))
    b = r.meta["bias"]["gyr"]
    np.testing.assert_allclose(b.mean(axis=0), [0.1, -0.2, 0.0], atol=2e-4)
    sig = 1e-3 * math.sqrt(2 * math.log(2) / math.pi) / sm._GM_PEAK
    assert np.all(rel((b - b.mean(axis=0)).std(axis=0), sig) < 0.05)
    x = b[:, 0] - b[:, 0].mean()
    phi = np.dot(x[1:], x[:-1]) / np.dot(x, x)
    assert abs(phi - math.exp(-0.01 / 0.1)) < 0.01
    # turn-on bias: constant within a run, different between seeds
    runs = [simulate("static", rate=10, duration=10, seed=s, noise=only(turn_on=[0.05] * 3)).gyr
            for s in range(40)]
    assert all(np.ptp(g, axis=0).max() == 0 for g in runs)
    firsts = np.array([g[0] for g in runs])
    assert 0.025 < firsts.std() < 0.075


def test_gauss_markov_allan_peak_sits_on_b_floor():
    B, tau_c, rate = 2e-3, 0.5, 50.0
    r = simulate("static", rate=rate, duration="30min", seed=5,
                 noise=only(bias_instability=[B] * 3, bias_tau=tau_c, bias_model="gm"))
    _, ad, _, _ = allantools.oadev(r.gyr[:, 0], rate=rate, data_type="freq",
                                   taus=np.array([sm.GM_PEAK_TAU * tau_c]))
    assert rel(ad[0], B * math.sqrt(2 * math.log(2) / math.pi)) < 0.1


def test_flicker_bias_instability_flat_floor():
    """The default B model: Allan deviation flat on B sqrt(2 ln2/pi) over two decades."""
    B, tau_c, rate = 1e-3, 0.5, 50.0
    r = simulate("static", rate=rate, duration="1h", seed=8,
                 noise=only(bias_instability=[B] * 3, bias_tau=tau_c))
    taus = tau_c * np.logspace(np.log10(sm.FLICKER_FLAT[0]), np.log10(sm.FLICKER_FLAT[1]), 6)
    for i in range(3):
        _, ad, _, _ = allantools.oadev(r.gyr[:, i], rate=rate, data_type="freq", taus=taus)
        assert np.all(rel(ad, B * math.sqrt(2 * math.log(2) / math.pi)) < 0.12), ad
    # outside the band it rolls off (so the band is real, not a constant)
    _, hi, _, _ = allantools.oadev(r.gyr[:, 0], rate=rate, data_type="freq", taus=[800 * tau_c])
    assert hi[0] < 0.6 * B * math.sqrt(2 * math.log(2) / math.pi)


def test_quantisation_noise_q_allan():
    Q, rate = 1e-4, 100.0
    r = simulate("static", rate=rate, duration=300, noise=only(quant_noise=[Q] * 3), seed=6)
    g = r.gyr[:, 0]
    assert rel(g.std(), math.sqrt(2) * Q * rate) < 0.03         # differenced angle error
    taus = np.array([0.05, 0.2, 1.0])
    _, ad, _, _ = allantools.oadev(g, rate=rate, data_type="freq", taus=taus)
    assert np.all(rel(ad, math.sqrt(3) * Q / taus) < 0.1)


def test_quantisation_step_visible():
    r = simulate("static", rate=50, duration=60, seed=1)          # paper defaults: chips' LSBs
    for arr, lsb in ((r.gyr, sm.ITG3200_LSB), (r.acc, sm.ADXL345_LSB), (r.mag, sm.HMC5883L_LSB)):
        k = arr / lsb
        np.testing.assert_allclose(k, np.round(k), atol=1e-9)
        steps = np.unique(np.round(np.abs(np.diff(arr[:, 2])) / lsb))
        assert steps[0] == 0 and 1 in steps                         # moves by whole LSBs
    clean = simulate("static", rate=50, duration=60, noise="none")
    assert np.ptp(clean.acc[:, 2]) == 0 and clean.acc[0, 2] == -G  # no rounding when clean


def test_paper_defaults_match_tables():
    s = paper_sensors()
    np.testing.assert_allclose(s.gyr.white, sm.PAPER_GYR_SIGMA_WN / math.sqrt(50))
    np.testing.assert_allclose(s.gyr.random_walk, sm.PAPER_GYR_SIGMA_RW * math.sqrt(50))
    np.testing.assert_allclose(s.acc.random_walk[0], 0.0)
    # the output's total per-sample white sigma (white + LSB rounding) at 50 Hz is the table's
    r = simulate("static", rate=50, duration="10min", seed=9)
    for arr, want in ((r.gyr, sm.PAPER_GYR_SIGMA_WN), (r.acc, sm.PAPER_ACC_SIGMA_WN),
                      (r.mag, sm.HMC5883L_SIGMA_WN)):
        got = np.diff(arr, axis=0).std(axis=0) / math.sqrt(2)
        assert np.all(rel(got, want) < 0.03), (got, want)


def test_saturation_clips():
    r = simulate("random", rate=50, duration=40, seed=1, noise=SensorSet(
        gyr=SensorModel(range=0.5), acc=SensorModel(range=5.0)))
    assert np.abs(r.gyr).max() == 0.5 and np.sum(np.abs(r.gyr) == 0.5) > 10
    np.testing.assert_array_equal(r.acc.min(), -5.0)
    assert np.all(np.abs(r.acc) <= 5.0)


def test_hard_and_soft_iron():
    S = np.array([[1.1, 0.05, 0.0], [0.05, 0.9, 0.02], [0.0, 0.02, 1.05]])
    h = np.array([12.0, -8.0, 30.0])
    ideal = simulate("random", rate=20, duration=30, noise="none")
    dist = simulate("random", rate=20, duration=30, noise="none", hard_iron=h, soft_iron=S.ravel())
    np.testing.assert_allclose(dist.mag, ideal.mag @ S.T + h, atol=1e-12)
    np.testing.assert_array_equal(dist.gyr, ideal.gyr)
    gb = simulate("static", rate=20, duration=3, noise="none", gyr_bias=[0.01, 0.02, -0.03])
    np.testing.assert_allclose(gb.gyr, np.tile([0.01, 0.02, -0.03], (60, 1)))


# ---------------------------------------------------------------- noise files
def test_noise_file_from_allan(tmp_path):
    doc = {"rate": 50.0,
           "gyr": {"N": [1e-4, 2e-4, None], "K": None, "B": [1e-5, 1e-5, 1e-5], "B_tau": 20.0,
                   "Q": None, "R": None},
           "acc": {"N": [1e-3] * 3, "K": [1e-4, None, 1e-4], "B": None, "Q": None, "R": None},
           "mag": None}
    p = tmp_path / "allan.json"
    p.write_text(json.dumps(doc))
    s = sensors_from_noise(p)
    np.testing.assert_allclose(s.gyr.white, [1e-4, 2e-4, 0.0])
    assert s.gyr.random_walk is None and s.gyr.quant_noise is None
    np.testing.assert_allclose(s.gyr.bias_tau, 20.0)
    assert s.gyr.bias_model == "flicker"
    np.testing.assert_allclose(s.acc.random_walk, [1e-4, 0, 1e-4])
    assert s.mag.white is None and s.gyr.lsb is None          # identified N already holds the LSB
    r = simulate("static", rate=100, duration=120, noise=str(p), seed=3)
    assert rel(r.acc[:, 1].std(), 1e-3 * 10) < 0.05
    assert np.ptp(r.mag, axis=0).max() == 0.0
    assert r.meta["sensors"]["source"] == str(p)


@pytest.mark.parametrize("text", ["{not json", "[1, 2, 3]", '{"rate": 50}',
                                  '{"gyr": {"N": [1, 2]}}', '{"gyr": {"N": [-1, 0, 0]}}',
                                  '{"gyr": {"N": ["a", 0, 0]}}', '{"gyr": 5}',
                                  '{"gyr": {"N": [1, 1, 1], "B": [1, 1, 1], "B_tau": -3}}',
                                  '{"gyr": {"B": [1, 1, 1], "B_model": "pink"}}'])
def test_bad_noise_file(tmp_path, text):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(InputError):
        sensors_from_noise(p)
    assert main(["simulate", "--noise", str(p), "-o", str(tmp_path / "o.csv")]) == 2


# ---------------------------------------------------------------- command line
def test_cli_writes_csv(tmp_path, capsys):
    out = tmp_path / "sim.csv"
    rc = main(["simulate", "--profile", "static", "--rate", "50", "--duration", "90s", "--seed", "1",
               "-o", str(out)])
    assert rc == 0
    lines = out.read_text().splitlines()
    meta = [ln for ln in lines if ln.startswith("#")]  # the '# key: value' header (io/header.py)
    assert meta[0] == "# frame: ned" and any(ln.startswith("# units: t s, gyr rad/s") for ln in meta)
    header = lines[len(meta)].split(",")
    assert header == SENSOR_COLUMNS + TRUTH_COLUMNS
    data = np.loadtxt(out, delimiter=",", skiprows=len(meta) + 1)
    assert data.shape == (4500, 14)
    np.testing.assert_allclose(data[:, 6].mean(), -G, atol=0.3)   # the paper's z random walk drifts
    ref = simulate("static", rate=50, duration=90, seed=1)
    np.testing.assert_allclose(data[:, 4:7], ref.acc, rtol=1e-9)


def test_cli_options_frame_clean_magref(tmp_path):
    out = tmp_path / "s.csv"
    assert main(["simulate", "--profile", "static", "--duration", "2", "--clean", "--frame", "enu",
                 "--mag-ref", "20", "1", "-40", "--hard-iron", "1", "2", "3", "-o", str(out)]) == 0
    d = np.loadtxt([ln for ln in out.read_text().splitlines() if not ln.startswith("#")][1:],
                   delimiter=",")
    np.testing.assert_allclose(d[0, 4:7], [0, 0, G], atol=1e-8)
    np.testing.assert_allclose(d[0, 7:10], [1 + 1, 2 + 20, 3 + 40], atol=1e-8)


@pytest.mark.parametrize("args", [["--rate", "0"], ["--rate", "-1"], ["--rate", "x"],
                                  ["--duration", "soon"], ["--duration=-4h"],
                                  ["--profile", "loop"], ["--frame", "ecef"], ["--seed", "1.5"],
                                  ["--mag-ref", "0", "0", "0"], ["--mag-ref", "a", "0", "0"],
                                  ["--clean", "--noise", "x.json"], ["--noise", "/no/such.json"]])
def test_cli_bad_arguments_exit_2_one_line(tmp_path, capsys, args):
    rc = main(["simulate", *args, "-o", str(tmp_path / "o.csv")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("strapdown simulate: error:")
    assert not (tmp_path / "o.csv").exists()


def test_cli_missing_output_and_unwritable(tmp_path, capsys):
    assert main(["simulate"]) == 2
    assert main(["simulate", "--duration", "1", "-o", str(tmp_path / "no" / "dir" / "o.csv")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 2


def test_cli_subprocess(tmp_path):
    exe = REPO / ".venv" / "bin" / "strapdown"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "strapdown.cli.main"]
    ok = subprocess.run(cmd + ["simulate", "--profile", "random", "--duration", "5", "-o",
                               str(tmp_path / "r.csv")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert len([ln for ln in (tmp_path / "r.csv").read_text().splitlines() if not ln.startswith("#")]) == 201
    bad = subprocess.run(cmd + ["simulate", "--rate", "0", "-o", str(tmp_path / "b.csv")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "Traceback" not in bad.stderr


@pytest.mark.parametrize("text, seconds", [("1h30min", 5400.0), ("90s", 90.0), ("2.5", 2.5),
                                           ("1d", 86400.0), ("30 min", 1800.0)])
def test_one_duration_grammar_for_every_command(tmp_path, text, seconds):
    # simulate --duration and allan --max-tau read durations the same way
    from strapdown.duration import parse_duration
    assert parse_duration(text) == seconds
    import strapdown.cli.allan as allan_cli
    assert allan_cli.parse_duration is parse_duration
