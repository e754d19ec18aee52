"""Accuracy under the conditions a user meets: every BROAD trial (Laidig et al.
2021) at lower rates, with a late or mid-motion start, a gyro bias step, a
missing magnetometer, and in 6D; mekf (C defaults), VQF (defaults) and x-io
Fusion (imufusion, defaults) in the same run, total / heading / inclination
RMSE (deg, movement samples).

    .venv/bin/python bench/bench_conditions.py [BROAD_DIR] [--quick] [--write-docs]
        [--param NAME=VALUE ...] [--trials PATTERN]

Conditions (each applied to the 285.7 Hz recording):
  native                  the recording as it is
  block R Hz              time-weighted means over each 1/R s (an averaging board); the sample
                          is stamped, and scored, at the end of its block
  board R Hz              the SEN-10724 path: ITG-3200 DLPF (20 Hz at <= 50 Hz, 42 Hz at
                          <= 100 Hz) and ADXL345 bandwidth (half its ODR, ODR ~ 2x rate) as the
                          firmware configures them, approximated by a causal 2nd-order
                          Butterworth low-pass of that bandwidth, then point sampling;
                          magnetometer (HMC5883L, no filter) sampled as it is
  first 40 s cut          the first 40 s dropped (most trials then start in motion)
  start 5 s into motion   starts 5 s after the first movement sample
  bias step B deg/s       B deg/s added to every gyro axis from the first movement sample on
  mag missing middle 1/3  magnetometer NaN (VQF, Fusion: zero, which both skip) for the middle third
  6D                      no magnetometer at all; VQF's 6D output, Fusion without magnetometer;
                          only inclination is meaningful

Ratios are mekf / VQF on the same trial and condition (6D: inclination, else total).
Readers and metrics: strapdown.io, strapdown.analysis.evaluate (one implementation)."""
from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import re
import sys
import time
from pathlib import Path

import numpy as np
from _docs import write_section

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DIR = REPO.parent / "shared" / "data" / "broad"
DEG = math.pi / 180

CONDITIONS = ["native", "block 100 Hz", "block 50 Hz", "block 40 Hz", "board 100 Hz",
              "board 50 Hz", "board 40 Hz", "first 40 s cut", "start 5 s into motion",
              "bias step 0.3 deg/s", "bias step 1 deg/s", "mag missing middle 1/3", "6D"]
QUICK = ["native", "block 50 Hz", "board 40 Hz", "start 5 s into motion", "bias step 1 deg/s",
         "mag missing middle 1/3", "6D"]
METHODS = ["mekf", "vqf", "fusion"]
METRICS = ("total", "heading", "inclination")


# ---- conditions -------------------------------------------------------------------------------

def block_means(t, x, rate):
    """Time-weighted means of the zero-order-hold signal x over [t_k - 1/rate, t_k], t_k on a
    uniform grid starting one block after t[0]."""
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
    edges = np.concatenate([[t[0]], t + dt])
    cum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x * dt[:, None], axis=0)])
    T = 1.0 / rate
    tk = t[0] + T * np.arange(1, int((edges[-1] - t[0]) / T) + 1)
    c1 = np.stack([np.interp(tk, edges, cum[:, i]) for i in range(x.shape[1])], 1)
    c0 = np.stack([np.interp(tk - T, edges, cum[:, i]) for i in range(x.shape[1])], 1)
    return tk, (c1 - c0) / T


def latest_index(t, tk):
    """Index of the last raw sample at or before each tk (what a board reads at tk)."""
    return np.clip(np.searchsorted(t, tk + 1e-9, side="right") - 1, 0, len(t) - 1)


def butter_lp(x, fc, fs):
    from scipy.signal import butter, lfilter, lfilter_zi
    b, a = butter(2, min(fc / (fs / 2), 0.99))
    zi = lfilter_zi(b, a)
    return np.stack([lfilter(b, a, x[:, i], zi=zi * x[0, i])[0] for i in range(x.shape[1])], 1)


def board_bandwidths(rate):
    """(gyro DLPF, accelerometer bandwidth) in Hz as examples/strapdown_imu/sen10724.cpp sets
    them for a sample rate: ITG-3200 DLPF_CFG 4/3/2 = 20/42/98 Hz; ADXL345 ODR the first of
    50, 100, 200, 400 Hz that is >= 2x rate, bandwidth ODR/2."""
    gyr = 20.0 if rate <= 50 else (42.0 if rate <= 100 else 98.0)
    odr = 50.0
    while odr < 400 and odr < 2 * rate:
        odr *= 2
    return gyr, odr / 2


def motion_onset(rec):
    mv = rec.movement
    return int(np.argmax(mv)) if mv is not None and mv.any() else 0


def apply(rec, cond):
    """(t, gyr, acc, mag, q_ref, movement) of one trial under one condition."""
    t, gyr, acc, mag = rec.t, rec.gyr.copy(), rec.acc.copy(), rec.mag.copy()
    q, mv = rec.q_ref, rec.movement
    if cond.startswith("block") or cond.startswith("board"):
        rate = float(cond.split()[1])
        if cond.startswith("block"):
            tk, g = block_means(t, gyr, rate)
            _, a = block_means(t, acc, rate)
            _, m = block_means(t, mag, rate)
        else:
            fs = rec.rate
            tk = t[0] + np.arange(1, int((t[-1] - t[0]) * rate) + 1) / rate
            fg, fa = board_bandwidths(rate)
            k = latest_index(t, tk)
            g, a, m = butter_lp(gyr, fg, fs)[k], butter_lp(acc, fa, fs)[k], mag[k]
        k = latest_index(t, tk)  # truth and movement mask at the time the sample is delivered
        return tk, g, a, m, q[k], mv[k]
    if cond == "first 40 s cut" or cond == "start 5 s into motion":
        t0 = t[0] + 40.0 if cond == "first 40 s cut" else t[motion_onset(rec)] + 5.0
        s = slice(int(np.searchsorted(t, t0)), None)
        return t[s], gyr[s], acc[s], mag[s], q[s], mv[s]
    if cond.startswith("bias step"):
        b = float(cond.split()[2]) * DEG
        gyr[motion_onset(rec):] += b
    elif cond == "mag missing middle 1/3":
        n = len(t)
        mag[n // 3: 2 * n // 3] = np.nan
    elif cond == "6D":
        mag[:] = np.nan
    elif cond != "native":
        raise ValueError(cond)
    return t, gyr, acc, mag, q, mv


# ---- methods ----------------------------------------------------------------------------------

def run_mekf(t, gyr, acc, mag, mag_ref, up, params):
    from strapdown.attitude import core as _core
    c = _core.core("float64")
    arr = lambda a: np.ascontiguousarray(a, float)  # noqa: E731
    q, _, _ = c.mekf(arr(t - t[0]), arr(gyr), arr(acc), arr(mag), arr(mag_ref), up, dict(params))
    return np.asarray(q)


def run_baseline(name, t, gyr, acc, mag):
    """VQF / Fusion through the library's one runner (analysis.evaluate: defaults, its NaN
    policy: a missing magnetometer sample is skipped, no field at all is 6D)."""
    from strapdown.analysis import evaluate as ev
    from strapdown.recording import Recording
    rec = Recording(t, gyr, acc, mag, None, None, "enu", {"rate": 1.0 / float(np.median(np.diff(t)))})
    return ev.run_baseline(name, rec)


def trial_job(args):
    path, conds, params = args
    import strapdown.attitude.mekf  # noqa: F401
    from strapdown import attitude, io
    from strapdown.analysis import evaluate as ev
    rec = io.load(path)
    assert rec.frame == "enu"  # BROAD; VQF and Fusion run in ENU here
    inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=rec.frame)
    mag_ref, up = np.asarray(inp.mag_ref, float), 1
    out = {}
    for cond in conds:
        t, g, a, m, q_ref, mv = apply(rec, cond)
        qs = {"mekf": run_mekf(t, g, a, m, mag_ref, up, params),
              "vqf": run_baseline("vqf", t, g, a, m), "fusion": run_baseline("imufusion", t, g, a, m)}
        out[cond] = {k: ev.rmse(v, q_ref, mv) for k, v in qs.items()}
    return Path(path).stem, out


def run(files, conds, params, workers=2):
    jobs = [(str(f), conds, params) for f in files]
    if workers > 1:
        with mp.get_context("spawn").Pool(min(workers, 2)) as pool:
            res = pool.map(trial_job, jobs)
    else:
        res = [trial_job(j) for j in jobs]
    return dict(res)


# ---- report -----------------------------------------------------------------------------------

def summarise(res, conds):
    """cond -> {method: mean rmse dict, worst: (trial, ratio), ratio_mean, ...}"""
    s = {}
    for cond in conds:
        key = "inclination" if cond == "6D" else "total"
        d = {m: {k: float(np.mean([res[n][cond][m][f"{k}_rmse_deg"] for n in res]))
                 for k in METRICS} for m in METHODS}
        ratios = {n: res[n][cond]["mekf"][f"{key}_rmse_deg"] / res[n][cond]["vqf"][f"{key}_rmse_deg"]
                  for n in res}
        worst = max(ratios, key=ratios.get)
        d["worst"] = (worst, ratios[worst])
        d["ratio"] = d["mekf"][key] / d["vqf"][key]
        d["incl_ok"] = d["mekf"]["inclination"] <= d["vqf"]["inclination"]
        d["key"] = key
        s[cond] = d
    return s


def table(s, res):
    lines = ["| condition | mekf | VQF | Fusion | mekf/VQF | incl. ≤ VQF | worst trial (mekf/VQF) |",
             "|---|---|---|---|---|---|---|"]
    c = lambda d: " / ".join(f"{d[k]:.2f}" for k in METRICS)  # noqa: E731
    for cond, d in s.items():
        mark = "" if (d["ratio"] <= 0.85 or cond == "6D") else " ✗"
        if cond == "6D":
            mark = "" if d["ratio"] <= 1.0 else " ✗"
        lines.append(f"| {cond} | {c(d['mekf'])} | {c(d['vqf'])} | {c(d['fusion'])} | "
                     f"{d['ratio']:.2f}{mark} | {'yes' if d['incl_ok'] else 'no'} | "
                     f"{d['worst'][0][:2]}: {d['worst'][1]:.2f}{' ✗' if d['worst'][1] > 2 else ''} |")
    return "\n".join(lines) + "\n"


def per_trial(res, conds):
    names = list(res)
    lines = ["| condition | " + " | ".join(n[:2] for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for cond in conds:
        key = "inclination" if cond == "6D" else "total"
        lines.append(f"| {cond} | " + " | ".join(
            f"{res[n][cond]['mekf'][key + '_rmse_deg']:.2f} ({res[n][cond]['vqf'][key + '_rmse_deg']:.2f})"
            for n in names) + " |")
    return "\n".join(lines) + "\n"


def write_docs(text: str) -> None:
    write_section('Accuracy under conditions (BROAD)', text, after='Accuracy on BROAD')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("broad_dir", nargs="?", type=Path, default=DEFAULT_DIR)
    ap.add_argument("--quick", action="store_true", help=f"only: {', '.join(QUICK)}")
    ap.add_argument("--conditions", help="comma-separated subset of the conditions")
    ap.add_argument("--trials", help="regular expression on trial names")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="mekf parameter override (development; the docs use the defaults)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--write-docs", action="store_true",
                    help="replace the '## Accuracy under conditions (BROAD)' section of docs/benchmarks.md")
    a = ap.parse_args(argv)
    files = sorted(a.broad_dir.glob("*.mat"))
    if a.trials:
        files = [f for f in files if re.search(a.trials, f.stem)]
    if not files:
        sys.exit(f"no BROAD trials in {a.broad_dir}")
    conds = QUICK if a.quick else CONDITIONS
    if a.conditions:
        conds = [c.strip() for c in a.conditions.split(",")]
        bad = [c for c in conds if c not in CONDITIONS]
        if bad:
            sys.exit(f"unknown condition(s) {bad}; known: {CONDITIONS}")
    params = {}
    for kv in a.param:
        k, _, v = kv.partition("=")
        params[k] = float(v)
    if a.write_docs and (params or a.quick or a.trials or a.conditions):
        sys.exit("--write-docs takes the full run with the defaults only")
    t0 = time.time()
    res = run(files, conds, params, a.workers)
    s = summarise(res, conds)
    text = (f"`.venv/bin/python bench/bench_conditions.py --write-docs` ({len(res)} trials of "
            f"`../shared/data/broad`, float64 core, {len(conds)} conditions, one run, "
            f"{time.time() - t0:.0f} s with 2 workers). Each cell is the mean over the trials of "
            "total / heading / inclination RMSE in degrees (movement samples); every method with "
            "its defaults. `mekf/VQF` is the ratio of the mean totals (6D: of the inclinations; "
            "the target is ≤ 0.85, 6D ≤ 1), ✗ marks a missed target; the worst trial is the one "
            "with the largest mekf/VQF ratio (target ≤ 2). How each condition is made: "
            "the docstring of `bench/bench_conditions.py`. mekf's `bias_rw`, `head_rw`, "
            "`tilt_init` and `mag_tau` were chosen leave-one-group-out on these trials "
            "(undisturbed vs disturbed; the held-out scores are in docs/filters.md, \"How the "
            "defaults were chosen\"; for `mag_tau` the two folds differ and its value uses both "
            "groups, so these figures are not held out for it), the online "
            "magnetometer offset (`mag_off_rw`) on simulation, but its switch threshold after "
            "seeing trials 26 and 32, which are not held out for it (docs/filters.md); the bias "
            "variance growth (`drift_time`) on simulation (`bench/tune_drift_time.py`), though "
            "these trials were also run with two other values of it during development "
            "(docs/filters.md); every other value from the sensor or the physics of the "
            "motion.\n\n" + table(s, res) +
            "\nPer trial, mekf (VQF) total RMSE in degrees (6D: inclination):\n\n" +
            per_trial(res, conds))
    print(text)
    if a.write_docs:
        write_docs(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
