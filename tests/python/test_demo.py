"""`strapdown demo` (what the README's `make demo` runs) end to end, and the paper's
workflow it shows: Allan noise parameters set the filters' covariances."""
import json

import numpy as np

import strapdown
from strapdown.analysis import noise
from strapdown.cli.main import main
from strapdown.sensors import simulate


def test_demo_writes_its_results(tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["demo", "-o", str(out)]) == 0, capsys.readouterr().err
    for name in ("allan.json", "allan.png", "errors.json", "errors.md", "paper_attitude.png",
                 "paper_estimate.csv", "gyro_bias_attitude.png"):
        assert (out / name).stat().st_size > 0, name
    rows = {(r["scenario"], r["filter"]): r["total_rmse_deg"]
            for r in json.loads((out / "errors.json").read_text())}
    # the Allan-parameterised augmented EKF follows a biased gyro; the gyro alone does not
    assert rows[("gyro_bias", "ekf_rw_allan")] < 1.0 < rows[("gyro_bias", "gyro_zero")]


def test_filter_params_go_to_any_filter_as_they_are(tmp_path):
    """filter_params' result is parameters only: passed whole to every filter (and to
    `estimate --noise`), where a key no filter knows is an error."""
    static = simulate("static", rate=100, duration=120, seed=4)
    res = strapdown.allan_deviation(np.column_stack([static.gyr, static.acc, static.mag]), 100.0,
                                    columns=[f"{k}_{a}" for k in ("gyr", "acc", "mag") for a in "xyz"])
    d = noise.identify(res)
    p = noise.filter_params(d, 50.0)
    assert set(p) == {"gyr_noise", "bias_rw", "meas_var"}
    rec = simulate("paper", rate=50, duration=20, seed=1)
    for f in ("ekf", "ekf_rw", "mekf"):
        q = strapdown.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, filter=f,
                               mag_ref=rec.meta["mag_ref_ned"], **p)
        assert np.isfinite(q[-100:]).all(), f
    noise.save_noise(d, tmp_path / "n.json")
    from strapdown.recording import write_csv
    write_csv(rec, tmp_path / "log.csv")
    assert main(["estimate", str(tmp_path / "log.csv"), "-o", str(tmp_path / "e.csv"), "--noise",
                 str(tmp_path / "n.json"), "--filter", "all"]) == 0
