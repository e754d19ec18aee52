"""Noise identification: recovery of known parameters, files, filter parameters, CLI loop."""
import json
import math

import numpy as np
import pytest
import yaml

from strapdown.analysis import noise as nz
from strapdown.analysis.allan import allan_deviation
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.recording import Recording, write_csv

FS = 50.0
N_SAMPLES = 720000 // 4  # 1 h at 50 Hz keeps the suite fast


def sim(params, n=N_SAMPLES, seed=0, axes=3):
    rng = np.random.default_rng(seed)
    return np.column_stack([nz.simulate(params, n, FS, rng) for _ in range(axes)])


def within(fit, name, true, k=3.0):
    v, e = fit.params[name], fit.errors[name]
    assert v is not None, f"{name} not identified"
    assert abs(v - true) <= k * e, f"{name} = {v:.4g} +- {e:.2g}, true {true:.4g}"
    assert e < 0.3 * true  # and the error is informative


@pytest.mark.parametrize("seed", [0, 1])
def test_recovers_white_and_random_walk(seed):
    true = {"N": 1.6e-4, "K": 2.7e-4}  # about the paper's gyroscope
    r = allan_deviation(sim(true, seed=seed), FS)
    for c in range(3):
        f = nz.fit_channel(r.tau, r.avar[:, c], r.clusters, r.samples)
        within(f, "N", true["N"])
        within(f, "K", true["K"])
        assert f.params["B"] is None and f.params["Q"] is None


def test_recovers_bias_instability_and_quantisation():
    true = {"N": 2e-3, "B": 1e-3, "Q": 2e-4}
    r = allan_deviation(sim(true, n=2**18, seed=4), FS)
    for c in range(3):
        f = nz.fit_channel(r.tau, r.avar[:, c], r.clusters, r.samples)
        for t in true:
            within(f, t, true[t])
        assert f.params["K"] is None


def test_no_random_walk_reported_where_absent():
    # the paper's accelerometer x: white noise only -> K null, with an upper limit
    acc = np.column_stack([sim({"N": 3.6e-3}, axes=1, seed=7)[:, 0],
                           sim({"N": 4.2e-3, "K": 1.6e-3}, axes=2, seed=8)])
    r = allan_deviation(acc, FS, columns=["acc_x", "acc_y", "acc_z"])
    d = nz.identify(r)
    assert d["acc"]["K"][0] is None and d["acc"]["sigma_rw"][0] is None
    assert d["acc"]["K_ul"][0] is not None and d["acc"]["K_ul"][0] < 1.6e-3
    assert d["acc"]["K"][1] == pytest.approx(1.6e-3, rel=0.3)
    # discrete values of the paper: sigma_wn = N sqrt(fs), sigma_rw = K / sqrt(fs)
    assert d["acc"]["sigma_wn"][1] == pytest.approx(d["acc"]["N"][1] * math.sqrt(FS))
    assert d["acc"]["sigma_rw"][2] == pytest.approx(d["acc"]["K"][2] / math.sqrt(FS))
    assert d["rate"] == FS and d["acc"]["unit"] == "m/s^2"


def test_model_and_simulation_agree():
    p = {"N": 1e-3, "K": 1e-4, "B": 5e-4, "Q": 1e-5, "R": 1e-7}
    tau = np.logspace(-1, 3, 9)
    expect = (3 * p["Q"] ** 2 / tau ** 2 + p["N"] ** 2 / tau + 2 * math.log(2) / math.pi * p["B"] ** 2
              + p["K"] ** 2 * tau / 3 + p["R"] ** 2 * tau ** 2 / 2)
    np.testing.assert_allclose(nz.model_avar(tau, p), expect, rtol=1e-12)
    y = nz.simulate({"B": 1.0}, 2**19, FS, 3)
    r = allan_deviation(y, FS, max_tau=100.0)
    flat = r.adev[4:12, 0]  # flicker floor sqrt(2 ln2 / pi) B
    np.testing.assert_allclose(flat, math.sqrt(nz.B_FACTOR), rtol=0.1)


def test_json_roundtrip_and_schema(tmp_path):
    y = np.hstack([sim({"N": 1.6e-4, "K": 2.7e-4}, seed=2), sim({"N": 3e-3}, seed=3),
                   sim({"N": 0.03}, seed=4)])
    cols = [f"{s}_{a}" for s in ("gyr", "acc", "mag") for a in "xyz"]
    r = allan_deviation(y, FS, columns=cols)
    d = nz.identify(r)
    nz.save_noise(d, tmp_path / "n.json")
    raw = json.loads((tmp_path / "n.json").read_text())
    assert raw["rate"] == FS
    for g in ("gyr", "acc", "mag"):
        for k in ("N", "K", "B", "Q", "R", "sigma_wn", "sigma_rw", "N_err"):
            assert len(raw[g][k]) == 3
    assert raw["acc"]["K"] == [None, None, None]
    back = nz.load_noise(tmp_path / "n.json")
    assert back["gyr"]["N"] == pytest.approx(d["gyr"]["N"])
    # the simulator reads the same file
    from strapdown.sensors.sensor_models import sensors_from_noise
    s = sensors_from_noise(str(tmp_path / "n.json"))
    np.testing.assert_allclose(s["gyr"].white, d["gyr"]["N"])


def test_load_noise_errors(tmp_path):
    p = tmp_path / "bad.json"
    for text, msg in [("{", "not JSON"), ('{"gyr": {}}', "rate"), ('{"rate": 50}', "none of"),
                      ('{"rate": 50, "gyr": {"N": [1, 2]}}', "3 non-negative")]:
        p.write_text(text)
        with pytest.raises(InputError, match=msg):
            nz.load_noise(p)
    with pytest.raises(InputError, match="cannot read"):
        nz.load_noise(tmp_path / "missing.json")


def test_kalibr_yaml(tmp_path):
    d = {"rate": 200.0, "gyr": {"N": [1e-4, 2e-4, 1.5e-4], "K": [1e-5, None, 3e-5]},
         "acc": {"N": [1e-3, 1e-3, 2e-3], "K": [None, None, None], "K_ul": [4e-5, 5e-5, 1e-5]}}
    nz.kalibr_yaml(d, tmp_path / "imu.yaml", inflate=2.0, rostopic="/imu")
    y = yaml.safe_load((tmp_path / "imu.yaml").read_text())
    assert y == {"accelerometer_noise_density": 4e-3, "accelerometer_random_walk": 1e-4,
                 "gyroscope_noise_density": 4e-4, "gyroscope_random_walk": 6e-5,
                 "rostopic": "/imu", "update_rate": 200.0}


def test_filter_params_through_triad():
    d = {"rate": 50.0, "gyr": {"N": [1e-4, 2e-4, 3e-4], "K": [1e-5, None, 2e-5]},
         "acc": {"N": [3e-3] * 3}, "mag": {"N": [0.03] * 3}}
    p = nz.filter_params(d, 40.0)
    np.testing.assert_allclose(p["gyr_noise"], [1e-4, 2e-4, 3e-4])
    np.testing.assert_allclose(p["bias_rw"], [1e-5, 0.0, 2e-5])
    assert p["meas_var"].shape == (4,) and np.all(p["meas_var"] > 0)
    # linear regime: twice the noise -> four times the variance; rate enters as sigma^2 = N^2 rate
    d2 = json.loads(json.dumps(d))
    d2["acc"]["N"] = [6e-3] * 3
    d2["mag"]["N"] = [0.06] * 3
    q = nz.filter_params(d2, 40.0)
    assert q["meas_var"][0] == pytest.approx(4 * p["meas_var"][0], rel=0.02)
    assert nz.filter_params(d, 160.0)["meas_var"][0] == pytest.approx(4 * p["meas_var"][0], rel=0.02)
    # seeded: reproducible; small angles: var(q) ~ var(angle)/16 per component on average
    assert nz.filter_params(d, 40.0)["meas_var"][0] == p["meas_var"][0]
    assert 1e-9 < p["meas_var"][0] < 1e-4
    with pytest.raises(InputError):
        nz.filter_params({"rate": 50, "acc": {"N": [1, 1, 1]}}, 40.0)


def test_cli_closes_the_loop(tmp_path, capsys):
    """Recordings with known noise -> `strapdown allan` -> the same parameters back."""
    n = N_SAMPLES
    gyr = sim({"N": 1.585e-4, "K": 2.74e-4}, n, seed=11)
    acc = np.column_stack([sim({"N": 3.6e-3}, n, 12, 1)[:, 0], sim({"N": 4.2e-3, "K": 1.6e-3}, n, 13, 2)])
    mag = sim({"N": 0.03}, n, seed=14) + [20, 0, 45]
    acc += [0, 0, -9.81]
    write_csv(Recording(np.arange(n) / FS, gyr, acc, mag), tmp_path / "static.csv")
    out, png = tmp_path / "allan.json", tmp_path / "allan.png"
    assert main(["allan", str(tmp_path / "static.csv"), "-o", str(out), "--plot", str(png),
                 "--kalibr", str(tmp_path / "imu.yaml"), "--max-tau", "15min", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "sigma_wn" in text and "gyroscope" in text
    d = nz.load_noise(out)
    for a in range(3):
        assert abs(d["gyr"]["N"][a] - 1.585e-4) < 3 * d["gyr"]["N_err"][a]
        assert abs(d["gyr"]["K"][a] - 2.74e-4) < 3 * d["gyr"]["K_err"][a]
    assert d["acc"]["K"][0] is None and d["acc"]["K"][2] is not None
    assert d["tau_range"][1] <= 900.0
    assert png.stat().st_size > 10000


def test_simulator_loop(tmp_path):
    """`strapdown simulate --profile static` (the paper's tables) -> allan recovers them."""
    from strapdown.sensors.sensor_models import PAPER_GYR_SIGMA_RW, PAPER_GYR_SIGMA_WN
    csv = tmp_path / "sim.csv"
    assert main(["simulate", "--profile", "static", "--duration", "1h", "--rate", "50", "-o", str(csv)]) == 0
    assert main(["allan", str(csv), "-o", str(tmp_path / "a.json"), "--max-tau", "15min",
                 "--no-progress"]) == 0
    d = nz.load_noise(tmp_path / "a.json")
    for a in range(3):
        e = d["gyr"]["N_err"][a] * math.sqrt(FS)
        assert abs(d["gyr"]["sigma_wn"][a] - PAPER_GYR_SIGMA_WN[a]) < 3 * e + 0.01 * PAPER_GYR_SIGMA_WN[a]
    # random walk of x and y is well above white noise within 15 min
    for a in (0, 1):
        e = d["gyr"]["K_err"][a] / math.sqrt(FS)
        assert abs(d["gyr"]["sigma_rw"][a] - PAPER_GYR_SIGMA_RW[a]) < 3 * e
