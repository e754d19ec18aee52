"""Batch throughput of the attitude filters (samples/s, one core), with VQF
and ahrs' EKF timed on the same data in the same run.

    .venv/bin/python bench/bench_filters.py [--n 1000000] [--repeat 5] [--ahrs-n 20000]
                                            [--core-dir DIR ...]

Data: smooth random motion at 100 Hz (numpy/scipy, seeded), NED sensors with
white noise and a constant gyro bias. Every figure is the best of --repeat
runs; inputs are converted to each core's dtype before timing. ahrs is pure
Python, so it runs on the first --ahrs-n samples and is extrapolated (its
cost per sample is constant). The table's last column is the ratio to VQF.
--core-dir also times the _core64/_core32 extensions found in DIR (e.g. the
build/ of a candidate core change) in the same run, next to the installed ones.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import time

import numpy as np
from scipy.spatial.transform import Rotation

import strapdown
from strapdown import _core32, _core64

RATE = 100.0
G = 9.80665
MAG_NED = np.array([19.5, -1.2, 45.0])  # µT
ACC_REF = np.array([0.0, 0.0, -1.0])


def simulate(n: int, seed: int = 1):
    """Truth from smooth random Euler angles (sums of random sinusoids, up to
    ~0.5 Hz), body rate from consecutive attitudes, noisy NED sensors."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    ang = np.zeros((n, 3))
    amp = np.array([0.6, 0.4, 2.0])  # roll, pitch, yaw (rad)
    for k in range(5):
        f = rng.uniform(0.005, 0.5, 3)
        ph = rng.uniform(0, 2 * np.pi, 3)
        ang += amp / (k + 1) * np.sin(2 * np.pi * f * t[:, None] + ph)
    truth = Rotation.from_euler("ZYX", ang[:, ::-1])
    # the constant rate that carries each attitude to the next, body frame
    w = (truth[:-1].inv() * truth[1:]).as_rotvec() * RATE
    gyr = np.vstack([w, w[-1:]])
    inv = truth.inv()
    acc = inv.apply([0.0, 0.0, -G])
    mag = inv.apply(MAG_NED)
    gyr = gyr + np.array([0.01, -0.02, 0.005]) + 0.003 * rng.standard_normal((n, 3))
    acc = acc + 0.05 * rng.standard_normal((n, 3))
    mag = mag + 0.5 * rng.standard_normal((n, 3))
    q_truth = np.roll(truth.as_quat(), 1, axis=1)  # scalar first
    return t, gyr, acc, mag, q_truth


def clock() -> float:
    """CPU time of this thread: every timed call runs in it (the C loops and
    VQF's), and unlike wall time it does not count the time another process
    holds the core, so figures from a shared machine stay comparable."""
    return time.thread_time()


def best_times(jobs: dict, repeat: int) -> dict:
    """Best time of each job over `repeat` rounds; the rounds interleave the
    jobs so a slow spell of the machine hits all of them alike."""
    best = {k: np.inf for k in jobs}
    for _ in range(repeat):
        for k, fn in jobs.items():
            t0 = clock()
            fn()
            best[k] = min(best[k], clock() - t0)
    return best


def rms_deg(q, q_truth, skip):
    q = np.asarray(q, np.float64)[skip:]
    tr = q_truth[skip:]
    d = np.minimum(np.linalg.norm(q - tr, axis=1), np.linalg.norm(q + tr, axis=1))
    return float(np.degrees(np.sqrt(np.nanmean((4 * np.arcsin(np.clip(d / 2, 0, 1))) ** 2))))


def ours(core, dt, t, gyr, acc, mag):
    """name -> zero-argument callable running one batch filter."""
    a = [np.ascontiguousarray(x, dtype=dt) for x in (t, gyr, acc, mag)]
    ar, mr = np.ascontiguousarray(ACC_REF, dt), np.ascontiguousarray(MAG_NED, dt)
    p = core.kf_default_params()
    v = lambda x: np.ascontiguousarray(x, dt)  # noqa: E731
    kf = lambda n_x: core.kf(n_x, *a, ar, mr, 0, v(p["gyr_noise"]), v(p["bias_rw"]),  # noqa: E731
                             v(p["meas_var"]), p["p0"], p["p0_bias"], p["gap_noise"])
    return {
        "triad": lambda: core.triad(a[2], a[3], ar, mr, 0),
        "gyro": lambda: core.gyro(*a, ar, mr, 0, None),
        "ekf": lambda: kf(4),
        "ekf_rw": lambda: kf(7),
    }


def _version(dist: str) -> str:
    from importlib.metadata import version

    try:
        return version(dist)
    except Exception:  # not installed as a distribution
        return "?"


def load_cores(d: str):
    """_core64 and _core32 extension modules from a build directory."""
    import glob
    import importlib.machinery
    import importlib.util

    mods = []
    for name in ("_core64", "_core32"):
        paths = glob.glob(os.path.join(d, name + ".*.so")) + glob.glob(os.path.join(d, name + ".*.pyd"))
        if not paths:
            raise SystemExit(f"{name} not found in {d}")
        loader = importlib.machinery.ExtensionFileLoader(name, paths[0])
        spec = importlib.util.spec_from_loader(name, loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
        mods.append(mod)
    return mods


def core_revision() -> str:
    """Commit of the checkout the installed core comes from (+ "-dirty" when
    src/ has uncommitted changes), so a table says which core it measured."""
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        rev = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--", "src", "python/bind",
                                "CMakeLists.txt"], capture_output=True, text=True, check=True).stdout
        return rev + ("-dirty" if dirty.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="samples (default 1e6 = 10^4 s at 100 Hz)")
    ap.add_argument("--repeat", type=int, default=5, help="runs per filter, best taken")
    ap.add_argument("--ahrs-n", type=int, default=20_000, help="samples for ahrs.filters.EKF")
    ap.add_argument("--core-dir", action="append", default=[],
                    help="also time the core extensions built in this directory")
    args = ap.parse_args(argv)

    import ahrs
    import vqf

    t, gyr, acc, mag, q_truth = simulate(args.n)
    n, skip = len(t), int(60 * RATE)
    rows = []  # (name, precision, samples/s, rms deg or None, note)

    builds = [("", _core64, _core32)] + [(d, *load_cores(d)) for d in args.core_dir]
    jobs, meta = {}, {}
    for note, c64, c32 in builds:
        for prec, core, dt in (("float64", c64, np.float64), ("float32", c32, np.float32)):
            for name, fn in ours(core, dt, t, gyr, acc, mag).items():
                if note and name in ("triad", "gyro"):
                    continue
                key = (name, prec, note)
                jobs[key] = fn
                meta[key] = (rms_deg(fn()[0], q_truth, skip), f"core from {note}" if note else "")
    # the public API end to end (validation, dtype conversion, float64 output)
    jobs["estimate"] = lambda: strapdown.estimate(gyr, acc, mag, rate=RATE, filter="ekf_rw",
                                                  mag_ref=MAG_NED)
    # VQF (C++ via Cython); it expects float64 C-contiguous arrays
    g64, a64, m64 = (np.ascontiguousarray(x, np.float64) for x in (gyr, acc, mag))
    jobs["vqf"] = lambda: vqf.VQF(1.0 / RATE).updateBatch(g64, a64, m64)
    best = best_times(jobs, args.repeat)
    vqf_rate = n / best["vqf"]
    for key, (err, note) in meta.items():
        rows.append((key[0], key[1], n / best[key], err, note))
    rows.append(("estimate(ekf_rw)", "float64", n / best["estimate"], None, "Python API incl. conversions"))
    rows.append(("vqf.VQF.updateBatch", "float64", vqf_rate, None, f"vqf {_version('vqf')}"))

    # ahrs EKF: pure Python per-sample loop, timed on a prefix and extrapolated
    m_ = min(args.ahrs_n, n)
    t0 = clock()
    ahrs.filters.EKF(gyr=gyr[:m_], acc=acc[:m_], mag=mag[:m_], frequency=RATE)
    sec = clock() - t0
    rows.append(("ahrs.filters.EKF", "float64", m_ / sec, None,
                 f"ahrs {_version('ahrs')}, {m_} samples, 1 run, extrapolated"))

    cpu = cpu_name()
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    print(f"Machine: {cpu}, {os.cpu_count()} logical CPUs; {platform.python_implementation()} "
          f"{platform.python_version()}, numpy {np.__version__}; {when}")
    built = datetime.datetime.fromtimestamp(os.path.getmtime(_core64.__file__), datetime.timezone.utc)
    print(f"Core: installed extension built {built:%H:%M UTC}, checkout now at {core_revision()} "
          f"({os.path.dirname(_core64.__file__)})")
    print(f"Data: {n} samples at {RATE:g} Hz (smooth random motion, noisy NED sensors, gyro bias), "
          f"best of {args.repeat} interleaved runs, thread CPU time; one thread")
    print()
    print("| filter | precision | M samples/s | × VQF | rms error (deg) | note |")
    print("|---|---|---:|---:|---:|---|")
    for name, prec, sps, err, note in rows:
        e = "" if err is None else f"{err:.2f}"
        print(f"| {name} | {prec} | {sps / 1e6:.3f} | {sps / vqf_rate:.2f} | {e} | {note} |")
    print()
    print("rms error: against the simulated truth after the first 60 s (sanity check, not tuned).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
