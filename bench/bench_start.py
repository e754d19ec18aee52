"""Convergence after a start in motion: for every BROAD trial started 5 s after its first
movement sample (and with the first 40 s cut), the time from the start until the total error
of mekf (C defaults) and of VQF (defaults), run on the same samples, falls below a threshold
and stays there (the error's 0.5 s running mean; "never" if it ends above it).

    .venv/bin/python bench/bench_start.py [BROAD_DIR] [--threshold DEG]

Conditions and methods: bench/bench_conditions.py (one implementation)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_conditions as bc  # noqa: E402

CONDITIONS = ["start 5 s into motion", "first 40 s cut"]


def settle_time(t, err_deg, thr):
    """Seconds from t[0] until the 0.5 s running mean of err_deg stays below thr (inf: never).
    Samples without a reference (NaN) are left out."""
    ok = np.isfinite(err_deg)
    t0, t, e = t[0], t[ok], err_deg[ok]
    n = max(1, int(round(0.5 / float(np.median(np.diff(t))))))
    c = np.concatenate([[0.0], np.cumsum(e)])
    k = np.arange(1, len(e) + 1)
    lo = np.maximum(k - n, 0)
    m = (c[k] - c[lo]) / (k - lo)  # causal: the mean over the last 0.5 s
    above = np.nonzero(m >= thr)[0]
    if not len(above):
        return 0.0
    if above[-1] == len(e) - 1:
        return float("inf")
    return float(t[above[-1] + 1] - t0)


def trial(args):
    path, thr = args
    from strapdown import attitude, io
    from strapdown.analysis import evaluate as ev
    rec = io.load(path)
    inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=rec.frame)
    out = {}
    for cond in CONDITIONS:
        t, g, a, m, q_ref, _ = bc.apply(rec, cond)
        qs = {"mekf": bc.run_mekf(t, g, a, m, np.asarray(inp.mag_ref, float), 1, {}),
              "vqf": bc.run_baseline("vqf", t, g, a, m)}
        out[cond] = {k: settle_time(t, np.degrees(ev.error_angles(q, q_ref)["total"]), thr)
                     for k, q in qs.items()}
    return Path(path).stem, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("broad_dir", nargs="?", type=Path, default=bc.DEFAULT_DIR)
    ap.add_argument("--threshold", type=float, default=5.0, help="degrees (default 5)")
    a = ap.parse_args(argv)
    files = sorted(a.broad_dir.glob("*.mat"))
    if not files:
        sys.exit(f"no BROAD trials in {a.broad_dir}")
    res = dict(map(trial, [(str(f), a.threshold) for f in files]))
    fmt = lambda s: "never" if s == float("inf") else f"{s:.1f}"  # noqa: E731
    print(f"seconds from the start until the total error stays below {a.threshold:g} deg, "
          "mekf (VQF)\n")
    print("| condition | " + " | ".join(n[:2] for n in res) + " | median |")
    print("|---|" + "---|" * (len(res) + 1))
    for cond in CONDITIONS:
        cells = [f"{fmt(res[n][cond]['mekf'])} ({fmt(res[n][cond]['vqf'])})" for n in res]
        med = {k: float(np.median([res[n][cond][k] for n in res])) for k in ("mekf", "vqf")}
        print(f"| {cond} | " + " | ".join(cells) + f" | {fmt(med['mekf'])} ({fmt(med['vqf'])}) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
