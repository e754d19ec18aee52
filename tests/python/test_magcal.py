"""Magnetometer calibration recovers known distortions, refuses bad coverage;
gyro bias from the initial rest."""
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from strapdown.calibration import gyro_bias, magcal
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.recording import Recording, write_csv

B = np.array([12.0, -7.5, 21.0])                        # hard iron, uT
S = np.array([[1.15, 0.06, -0.04], [0.06, 0.92, 0.03], [-0.04, 0.03, 1.04]])  # symmetric soft iron
R = 49.0


def _dirs(n, rng):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _raw(true, rng, noise=0.15):
    return true @ S.T + B + rng.normal(0, noise, true.shape)


def test_recovers_hard_and_soft_iron():
    rng = np.random.default_rng(1)
    raw = _raw(R * _dirs(3000, rng), rng)
    cal = magcal.fit(raw, field_uT=R)
    np.testing.assert_allclose(cal.hard_iron, B, atol=0.05)
    np.testing.assert_allclose(cal.soft_iron, np.linalg.inv(S), atol=2e-3)
    np.testing.assert_allclose(cal.soft_iron, cal.soft_iron.T)
    q = cal.quality
    assert q["norm_residual_pct_raw"] > 5 and q["norm_residual_pct"] < 0.6  # noise 0.15/49 = 0.3 %
    assert q["coverage"] > 0.95 and not cal.warnings
    out = magcal.apply(cal, raw)
    assert np.abs(np.linalg.norm(out, axis=1) / R - 1).max() < 0.02


def test_outliers_and_repeats_and_nan():
    rng = np.random.default_rng(2)
    raw = _raw(R * _dirs(800, rng), rng)
    raw = np.repeat(raw, 4, axis=0)          # slow magnetometer: each value 4 times
    raw[::97] += 40.0                         # disturbance spikes
    raw[5] = np.nan
    cal = magcal.fit(raw, field_uT=R)
    assert cal.quality["distinct_samples"] < 900 and cal.quality["outliers"] >= 20
    np.testing.assert_allclose(cal.hard_iron, B, atol=0.15)


def test_default_radius_keeps_scale_and_sphere_model():
    rng = np.random.default_rng(3)
    raw = R * _dirs(1000, rng) + B  # pure hard iron
    for model in ("ellipsoid", "sphere"):
        cal = magcal.fit(raw, model=model)
        assert cal.field_uT == pytest.approx(R, rel=1e-3)
        np.testing.assert_allclose(cal.soft_iron, np.eye(3), atol=1e-3)
        np.testing.assert_allclose(cal.hard_iron, B, atol=1e-3)


def test_refuses_rotation_about_one_axis():
    # yaw-only turning in a dipping field: the samples lie on a circle
    psi = np.linspace(0, 4 * np.pi, 2000)
    m_ned = np.array([18.6, 1.7, 46.5])
    body = np.column_stack([m_ned[0] * np.cos(psi) + m_ned[1] * np.sin(psi),
                            -m_ned[0] * np.sin(psi) + m_ned[1] * np.cos(psi), np.full_like(psi, m_ned[2])])
    rng = np.random.default_rng(4)
    with pytest.raises(InputError, match="about one axis only"):
        magcal.fit(_raw(body, rng), field_uT=R)


def test_refuses_or_warns_on_partial_coverage():
    rng = np.random.default_rng(5)
    d = _dirs(20000, rng)
    cap = d[d[:, 2] > np.cos(np.radians(25))][:500]        # a 25 deg cone: ~5 % of the sphere
    with pytest.raises(InputError, match="sphere|ellipsoid"):
        magcal.fit(_raw(R * cap, rng), field_uT=R)
    half = d[d[:, 2] > 0.5][:2000]                            # a quarter of the sphere
    cal = magcal.fit(_raw(R * half, rng, noise=0.02), field_uT=R)
    assert any("coverage" in w for w in cal.warnings)


def test_refuses_a_blob_from_too_little_rotation():
    # translation only: the field direction hardly changes, a small sphere fits the noise
    rng = np.random.default_rng(9)
    d = np.array([0.35, 0.1, 0.93]) + rng.normal(0, 0.03, (3000, 3))
    raw = _raw(R * d / np.linalg.norm(d, axis=1, keepdims=True), rng, noise=0.5)
    with pytest.raises(InputError, match="not a geomagnetic field|less constant|ellipsoid|sphere"):
        magcal.fit(raw)
    with pytest.raises(InputError, match="not a geomagnetic field|less constant|sphere"):
        magcal.fit(raw, model="sphere")


def test_refuses_wrong_unit():
    rng = np.random.default_rng(10)
    raw = _raw(R * _dirs(1000, rng), rng) * 1000  # nT taken as uT
    with pytest.raises(InputError, match="unit is wrong: check mag_unit"):
        magcal.fit(raw)


def test_json_roundtrip_and_apply_dict(tmp_path):
    rng = np.random.default_rng(6)
    raw = _raw(R * _dirs(500, rng), rng)
    cal = magcal.fit(raw, field_uT=R)
    p = tmp_path / "cal.json"
    magcal.save(cal, p)
    d = json.loads(p.read_text())
    assert d["format"] == "strapdown-magcal" and len(d["soft_iron"]) == 3
    np.testing.assert_allclose(magcal.apply(magcal.load(p), raw), magcal.apply(cal, raw))
    np.testing.assert_allclose(magcal.apply(d, raw), magcal.apply(cal, raw))
    p.write_text("{not json")
    with pytest.raises(InputError, match="not JSON"):
        magcal.load(p)
    with pytest.raises(InputError, match="hard_iron"):
        magcal.from_dict({"soft_iron": np.eye(3).tolist()})


@pytest.mark.parametrize("double", [False, True])
def test_c_header_compiles_and_matches(tmp_path, double):
    gcc = shutil.which("gcc") or shutil.which("cc")
    assert gcc, "a C compiler is needed for the firmware header test"
    rng = np.random.default_rng(7)
    raw = _raw(R * _dirs(500, rng), rng)
    cal = magcal.fit(raw, field_uT=R)
    (tmp_path / "cal.h").write_text(magcal.c_header(cal))
    (tmp_path / "t.c").write_text("""#include <stdio.h>
#include "cal.h"
int main(void) {
    const double raw[3] = {%r, %r, %r};
    int i, j;
    for (i = 0; i < 3; i++) {
        double s = 0;
        for (j = 0; j < 3; j++) s += SD_MAG_SOFT_IRON[i][j] * (raw[j] - SD_MAG_HARD_IRON[j]);
        printf("%%.9g\\n", s);
    }
    printf("%%.9g\\n", (double)SD_MAG_FIELD_UT);
    return 0;
}
""" % tuple(float(v) for v in raw[0]))
    inc = Path(__file__).resolve().parents[2] / "src"
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{inc}"] + (["-DSD_DOUBLE"] if double else [])
    subprocess.run([gcc, *flags, "-o", str(tmp_path / "t"), str(tmp_path / "t.c")], check=True)
    out = np.array(subprocess.run([str(tmp_path / "t")], capture_output=True, text=True,
                                  check=True).stdout.split(), float)
    np.testing.assert_allclose(out[:3], magcal.apply(cal, raw[:1])[0], atol=1e-4 if not double else 1e-9)
    assert out[3] == pytest.approx(R, rel=1e-6)


# ---- gyro bias ----------------------------------------------------------------------------

def _rest_then_move(rate=100.0, rest=3.0, total=8.0, bias=(0.01, -0.02, 0.005), seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(total * rate)) / rate
    gyr = np.array(bias) + rng.normal(0, 0.003, (len(t), 3))
    acc = np.array([0, 0, -9.81]) + rng.normal(0, 0.02, (len(t), 3))
    moving = t >= rest
    gyr[moving] += np.column_stack([np.sin(t[moving] * 3), 0.5 * np.cos(t[moving] * 2), np.ones(moving.sum())])
    return t, gyr, acc


def test_gyro_bias_detected_rest():
    t, gyr, acc = _rest_then_move()
    gb = gyro_bias.estimate(t, gyr, acc)
    assert gb.detected and 2.7 < gb.rest_s < 3.0
    np.testing.assert_allclose(gb.bias, [0.01, -0.02, 0.005], atol=4 * 0.003 / np.sqrt(gb.samples) + 1e-4)
    assert np.all(gb.stderr < 5e-4)


def test_gyro_bias_given_rest_and_errors():
    t, gyr, acc = _rest_then_move()
    gb = gyro_bias.estimate(t, gyr, acc, rest_s=2.0)
    assert not gb.detected and gb.samples == 201
    with pytest.raises(InputError, match="moves"):
        gyro_bias.estimate(t, gyr, acc, rest_s=5.0)
    t, gyr, acc = _rest_then_move(rest=0.2)
    with pytest.raises(InputError, match="no initial rest period"):
        gyro_bias.estimate(t, gyr, acc)


def test_cli_magcal(tmp_path, capsys):
    rng = np.random.default_rng(8)
    n = 2000
    t, gyr, acc = _rest_then_move(total=n / 100.0)
    mag = _raw(R * _dirs(n, rng), rng)
    p = tmp_path / "log.csv"
    write_csv(Recording(t, gyr, acc, mag), p)
    assert main(["magcal", str(p), "-o", str(tmp_path / "c.json"), "--header", str(tmp_path / "c.h"),
                 "--field-ut", str(R), "--gyro-bias"]) == 0
    d = json.loads((tmp_path / "c.json").read_text())
    np.testing.assert_allclose(d["hard_iron"], B, atol=0.1)
    assert d["meta"]["gyro_bias"]["bias"][0] == pytest.approx(0.01, abs=1e-3)
    assert "SD_MAG_SOFT_IRON" in (tmp_path / "c.h").read_text()
    # rotation about one axis: exit 2, one line
    psi = np.linspace(0, 20, n)
    flat = np.column_stack([30 * np.cos(psi), 30 * np.sin(psi), np.full(n, 40.0)])
    write_csv(Recording(t, gyr, acc, flat), p)
    capsys.readouterr()
    assert main(["magcal", str(p), "-o", str(tmp_path / "c2.json")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(err) == 1 and "one axis" in err[0]


def test_simulated_distortion_recovered_and_improves_estimate():
    # end to end: the simulator distorts the magnetometer, magcal undoes it, and the
    # attitude error against the simulator's truth drops
    from strapdown import pipeline
    from strapdown.sensors import PAPER_MAG_REF_NED, simulate
    rec = simulate("random", rate=50, duration=90, seed=1, hard_iron=B.tolist(), soft_iron=S.ravel().tolist())
    cal = magcal.fit(rec.mag, field_uT=float(np.linalg.norm(PAPER_MAG_REF_NED)))
    np.testing.assert_allclose(cal.hard_iron, B, atol=0.1)
    np.testing.assert_allclose(cal.soft_iron @ S, np.eye(3), atol=2e-3)
    assert cal.quality["coverage"] > 0.9 and cal.quality["norm_residual_pct"] < 1.5
    ref = list(PAPER_MAG_REF_NED)
    raw = pipeline.evaluate([("s", rec)], pipeline.Setup(mag_ref=ref), filters=["ekf_rw"],
                            baselines=[]).mean["ekf_rw"]
    fixed = pipeline.evaluate([("s", rec)], pipeline.Setup(mag_ref=ref, mag_cal=cal),
                              filters=["ekf_rw"], baselines=[]).mean["ekf_rw"]
    assert fixed["heading_rmse_deg"] < 3.0 < raw["heading_rmse_deg"]
