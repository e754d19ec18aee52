"""Accuracy of the recommended filter (mekf) on the shared BROAD trials, pinned
with a margin so that a regression fails CI (figures: docs/benchmarks.md,
'Accuracy on BROAD'). VQF (default parameters) runs in the same test as the
reference. Measured at commit time (8 trials, float64): mekf 1.72 / 1.62 / 0.54
deg total / heading / inclination, VQF 3.14 / 3.06 / 0.64. Three of the
conditions of bench/bench_conditions.py are pinned too (block means at 50 Hz,
magnetometer missing for the middle third, 6D, gyro bias step of 1 deg/s)."""
import json
from pathlib import Path

import numpy as np
import pytest

import strapdown.attitude.mekf  # noqa: F401  (registers "mekf")
from strapdown import attitude, io
from strapdown.analysis import evaluate as ev

METRICS = ("total", "heading", "inclination")


@pytest.fixture(scope="module")
def results(broad_dir):
    files = sorted(broad_dir.glob("*.mat"))
    assert len(files) >= 8, f"expected the 8 shared BROAD trials in {broad_dir}"
    groups = json.loads((broad_dir / "trials.json").read_text())["trials"]
    out = {}
    for f in files:
        rec = io.load(f)
        q = {}
        for prec in ("float64", "float32"):
            inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=rec.frame,
                                      precision=prec)
            q[prec] = attitude.run(inp, ["mekf"])["mekf"].q
        inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=rec.frame)
        q["lat0"] = attitude.run(inp, ["mekf"], {"mekf": {"latency": 0.0}})["mekf"].q
        q["vqf"] = ev.run_baseline("vqf", rec)
        out[f.stem] = {
            "rmse": {k: ev.rmse(v, rec.q_ref, rec.movement) for k, v in q.items()},
            "q": q, "groups": [g for g in groups[f.stem]["groups"] if g != "all_trials"]}
    return out


def mean(results, method, metric, trials=None):
    names = trials or list(results)
    return float(np.mean([results[n]["rmse"][method][f"{metric}_rmse_deg"] for n in names]))


def test_mekf_beats_vqf_on_total_and_inclination(results):
    assert mean(results, "float64", "total") < 0.6 * mean(results, "vqf", "total")
    assert mean(results, "float64", "inclination") < 0.9 * mean(results, "vqf", "inclination")
    assert mean(results, "float64", "heading") < 0.6 * mean(results, "vqf", "heading")


def test_mekf_accuracy_pinned(results):
    # measured 1.72 / 1.62 / 0.54; about 10 % headroom
    assert mean(results, "float64", "total") < 1.9
    assert mean(results, "float64", "heading") < 1.8
    assert mean(results, "float64", "inclination") < 0.6


def test_without_latency_tilt_at_least_on_par_with_vqf(results):
    # the latency propagation aside, the filter's own tilt: measured 0.634 vs VQF 0.638
    assert mean(results, "lat0", "inclination") < mean(results, "vqf", "inclination") + 0.005
    assert mean(results, "lat0", "total") < 0.6 * mean(results, "vqf", "total")


def test_every_group_within_bounds(results):
    names = {}
    for n, r in results.items():
        for g in r["groups"]:
            names.setdefault(g, []).append(n)
    assert {"undisturbed", "disturbed", "rotation", "translation"} <= set(names)
    for g, trials in names.items():
        # worst group at commit time: rotation, 2.45 total; worst tilt: stationary magnet 0.79
        assert mean(results, "float64", "total", trials) < 2.8, g
        assert mean(results, "float64", "inclination", trials) < 0.95, g
    for n, r in results.items():  # no trial breaks down (worst: 06 fast rotation, 3.22)
        assert r["rmse"]["float64"]["total_rmse_deg"] < 3.7, n


def test_float32_agrees_with_float64(results):
    for n, r in results.items():
        a, b = r["q"]["float32"], r["q"]["float64"]
        ok = np.isfinite(a).all(1) & np.isfinite(b).all(1)
        assert ok.mean() > 0.99, n
        dot = np.abs(np.sum(a[ok] * b[ok], axis=1) / np.linalg.norm(a[ok], axis=1)
                     / np.linalg.norm(b[ok], axis=1))
        worst = np.degrees(2 * np.arccos(np.clip(dot.min(), 0, 1)))
        assert worst < 0.05, (n, worst)  # measured worst 0.0077 deg (06 fast rotation)
        assert abs(r["rmse"]["float32"]["total_rmse_deg"]
                   - r["rmse"]["float64"]["total_rmse_deg"]) < 0.02, n


def test_parameters_from_the_allan_analysis_are_accepted(broad_dir):
    """Per-axis N and K (strapdown.analysis.noise.filter_params) enter the isotropic model as
    their RMS; keys of other filters (meas_var) are ignored; the result stays finite."""
    rec = io.load(sorted(broad_dir.glob("*.mat"))[0])
    n = 3000
    p = {"gyr_noise": [9e-5, 1e-4, 1.1e-4], "bias_rw": [1e-5, 1e-5, 1e-5], "meas_var": [1e-2] * 4}
    q = attitude.estimate(rec.gyr[:n], rec.acc[:n], rec.mag[:n], t=rec.t[:n], filter="mekf",
                          frame="enu", **p)
    q0 = attitude.estimate(rec.gyr[:n], rec.acc[:n], rec.mag[:n], t=rec.t[:n], filter="mekf",
                           frame="enu")
    assert np.isfinite(q).all()
    assert np.degrees(2 * np.arccos(min(1.0, abs(float(np.sum(q[-1] * q0[-1])))))) < 0.5


@pytest.fixture(scope="module")
def conditions(broad_dir):
    """mekf and VQF per trial under four bench conditions (the bench's own code)."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    import bench_conditions as bc
    out = {}
    for f in sorted(broad_dir.glob("*.mat")):
        rec = io.load(f)
        inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=rec.frame)
        for cond in ("block 50 Hz", "mag missing middle 1/3", "6D", "bias step 1 deg/s"):
            t, g, a, m, q_ref, mv = bc.apply(rec, cond)
            q = bc.run_mekf(t, g, a, m, np.asarray(inp.mag_ref), 1, {})
            qv = bc.run_baseline("vqf", t, g, a, m)
            out.setdefault(cond, []).append(
                (ev.rmse(q, q_ref, mv), ev.rmse(qv, q_ref, mv), np.isfinite(q).all()))
    return out


def _cmean(rows, which, metric):
    return float(np.mean([r[which][f"{metric}_rmse_deg"] for r in rows]))


def test_block_means_at_50_hz(conditions):
    # measured 2.05 / 1.85 / 0.80 vs VQF 3.56 / 3.35 / 1.08 (the output timing for averaged
    # samples; with sample_delay 0 the inclination was 1.83)
    rows = conditions["block 50 Hz"]
    assert _cmean(rows, 0, "total") < 0.7 * _cmean(rows, 1, "total")
    assert _cmean(rows, 0, "inclination") < 0.9 * _cmean(rows, 1, "inclination")
    assert _cmean(rows, 0, "total") < 2.3


def test_magnetometer_missing_for_the_middle_third(conditions):
    # measured 2.38 vs VQF 2.80 total; never NaN
    rows = conditions["mag missing middle 1/3"]
    assert all(r[2] for r in rows)
    assert _cmean(rows, 0, "total") < _cmean(rows, 1, "total")
    assert _cmean(rows, 0, "total") < 2.7


def test_6d_inclination_beats_vqf_6d(conditions):
    # measured 0.54 vs VQF 6D 0.64; the 6D start is from gravity alone, never NaN
    rows = conditions["6D"]
    assert all(r[2] for r in rows)
    assert _cmean(rows, 0, "inclination") < 0.95 * _cmean(rows, 1, "inclination")
    assert _cmean(rows, 0, "inclination") < 0.6


def test_gyro_bias_step_heading_pulled_back(conditions):
    # measured 7.73 vs VQF 6.54 total (1.18 x); without the heading variance growth from a
    # persistent heading innovation 12.27 (1.88 x), which fails the first check
    rows = conditions["bias step 1 deg/s"]
    assert all(r[2] for r in rows)
    assert _cmean(rows, 0, "total") < 1.3 * _cmean(rows, 1, "total")
    assert _cmean(rows, 0, "inclination") < _cmean(rows, 1, "inclination")
