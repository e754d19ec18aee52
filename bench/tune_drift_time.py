"""Choice of mekf's `drift_time` on simulation, not on BROAD: the gyro bias steps of
tests/c/test_mekf_robust.c (float64 core): steps of +-0.3 and +-1 deg/s on every axis, in
rotating motion without rest (at 90 s) and at the start of table-top motion after 30 s at rest
(turns about the vertical; the vertical bias is seen by the magnetometer only).

    .venv/bin/python bench/tune_drift_time.py [--values 0,10,20,40,80,160]

For each value: total RMS error (deg) from the step to the end and over the last 30 s, per
scenario, and their means over the eight. The default is the value with the smallest mean of
the two means (the whole error a step causes, and where the filter settles)."""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = REPO / "build" / "ctest" / "test_mekf_robust-f64"
LINE = re.compile(r"total ([0-9.]+) deg \(last 30 s\), ([0-9.]+) deg \(after\)")
STEPS = ("0.3", "-0.3", "1", "-1")
SCENARIOS = [f"{m} {s}" for m in ("rotating", "flat") for s in STEPS]


def run(drift_time: float, step: str) -> list[tuple[float, float]]:
    env = dict(os.environ, MEKF_DRIFT_TIME=str(drift_time), MEKF_STEP=step, MEKF_TEST_VERBOSE="1")
    out = subprocess.run([str(BIN)], env=env, capture_output=True, text=True).stdout
    return [(float(a), float(b)) for a, b in LINE.findall(out)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--values", default="0,10,20,40,80,160")
    a = ap.parse_args(argv)
    subprocess.run(["make", "-s", str(BIN.relative_to(REPO))], cwd=REPO, check=True)
    rows = []
    for v in [float(x) for x in a.values.split(",")]:
        res = {}
        for step in STEPS:
            lines = run(v, step)
            # the last two runs of the binary are the rotating step and the flat step
            res[f"rotating {step}"], res[f"flat {step}"] = lines[-2], lines[-1]
        after = sum(res[s][1] for s in SCENARIOS) / len(SCENARIOS)
        end = sum(res[s][0] for s in SCENARIOS) / len(SCENARIOS)
        rows.append((v, res, after, end))
    print("| drift_time (s) | " + " | ".join(SCENARIOS) + " | mean after | mean last 30 s | score |")
    print("|---" * (len(SCENARIOS) + 4) + "|")
    best = min(rows, key=lambda r: r[2] + r[3])
    for v, res, after, end in rows:
        cells = " | ".join(f"{res[s][1]:.2f} / {res[s][0]:.2f}" for s in SCENARIOS)
        mark = " (chosen)" if v == best[0] else ""
        print(f"| {v:g}{mark} | {cells} | {after:.2f} | {end:.2f} | {(after + end) / 2:.2f} |")
    print(f"\nchosen: drift_time = {best[0]:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
