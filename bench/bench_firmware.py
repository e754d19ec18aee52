"""Firmware benchmark: cycles (simavr, interrupts off), flash and static RAM of the
sketch, protocol bandwidth, and on-board float32 vs host float64 on the paper's
motion (strapdown simulate --profile paper) run through the simulated board.

    .venv/bin/python bench/bench_firmware.py [--duration 60]
"""
from __future__ import annotations

import argparse
import contextlib
import io as _io
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from strapdown.cli import hil
from strapdown.cli.main import main as cli
from strapdown.io import serial_protocol as sp

REPO = Path(__file__).resolve().parents[1]
F_CPU = 16e6
PAPER_MAG_REF = ["17.01406", "-6.55404", "-13.87684"]  # the simulator's default (uT, N E D)
TARGETS = {"ekf_step": 60000, "ekf_rw_step": 160000}


def report() -> dict:
    subprocess.run(["make", "-s", "-C", str(REPO), "firmware-report"], check=True,
                   capture_output=True)
    return json.loads((REPO / "build/firmware/report.json").read_text())


def board_run(traj: Path, mode: str, rate: int, work: Path) -> dict:
    dump = work / f"{mode}_{rate}.bin"
    with contextlib.redirect_stdout(_io.StringIO()):
        rc = cli(["hil", str(traj), "-o", str(work / f"{mode}_{rate}.csv"), "--mode", mode,
                  "--rate", str(rate), "--mag-ref", *PAPER_MAG_REF, "--uart-dump", str(dump)])
    assert rc == 0
    rows, dec, conv = hil.decode(dump.read_bytes())
    from strapdown import io
    rec = io.load(traj)
    params = {} if mode == "mekf" else hil.host_params(conv.config)
    res = hil.compare(rows, mode, "ned", np.array(PAPER_MAG_REF, float), "balanced", params,
                      rec, 0.0)
    busy = np.array([r["busy_us"] for r in rows])
    res.update(busy_med=float(np.median(busy)), busy_max=int(busy.max()),
               missed=int(rows[-1]["missed"]), frames=dec.stats()["frames"],
               dropped=dec.stats()["dropped"])
    return res


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0, help="paper motion, s (default 60)")
    a = ap.parse_args()
    rep = report()
    sec = rep["sections"]
    print("## Cycles on the ATmega328P (simavr, interrupts off, median of the bench ELF)")
    print(f"{'section':<20}{'cycles':>10}{'max':>10}{'ms @16MHz':>11}{'max rate Hz':>12}  target")
    for name in ["triad", "ekf_step", "ekf_rw_step", "mekf_step", "ekf_predict", "ekf_update",
                 "ekf_rw_predict", "ekf_rw_update", "kin_transition",
                 "triad_dcm", "dcm_to_quat", "quat_normalize",
                 "fp_mul", "fp_add", "fp_div", "fp_sqrt"]:
        s = sec[name]
        tgt = TARGETS.get(name)
        mark = "" if tgt is None else f"<= {tgt}: {'met' if s['median'] <= tgt else 'NOT met'}"
        print(f"{name:<20}{s['median']:>10.0f}{s['max']:>10.0f}{1e3 * s['median'] / F_CPU:>11.2f}"
              f"{F_CPU / s['median']:>12.0f}  {mark}")
    print()
    print(f"flash {rep['flash_bytes']} B (target <= 20480), static RAM {rep['ram_bytes']} B "
          f"(target <= 1229), of 32256 / 2048")
    for v in ["ekf", "ekf_rw", "mekf"]:
        r = subprocess.run(["make", "-s", "-C", str(REPO), "firmware", f"FW_VARIANT={v}"],
                           check=True, capture_output=True, text=True)
        print(f"  variant {v:<7} " + r.stdout.strip().splitlines()[-1])
    print()
    print("## Protocol bandwidth at 115200 baud (11520 B/s, 8N1)")
    for name, ftype, rate in [("RAW", sp.RAW, 50), ("EST", sp.EST, 40), ("EST", sp.EST, 50),
                              ("EST", sp.EST, 100)]:
        size = sp.OVERHEAD + sp.PAYLOAD_LEN[ftype]
        print(f"{name} {size} B x {rate} Hz = {size * rate} B/s = {100 * size * rate / 11520:.0f} %")
    print()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        traj = work / "paper.csv"
        with contextlib.redirect_stdout(_io.StringIO()):
            assert cli(["simulate", "--profile", "paper", "--rate", "200", "--duration",
                        str(a.duration), "-o", str(traj)]) == 0
        print(f"## Paper motion ({a.duration:.0f} s, simulated SEN-10724 noise), board vs host")
        print(f"{'mode':<8}{'rate':>5}{'samples':>8}{'max deg':>10}{'rms deg':>10}"
              f"{'truth rms':>10}{'step us':>9}{'missed':>7}")
        for mode, rate in [("ekf", 40), ("ekf_rw", 40), ("ekf", 50), ("ekf_rw", 50),
                           ("mekf", 40), ("mekf", 50)]:
            r = board_run(traj, mode, rate, work)
            print(f"{mode:<8}{rate:>5}{r['n']:>8}{r['max_deg']:>10.5f}{r['rms_deg']:>10.5f}"
                  f"{r.get('truth_rms_deg', float('nan')):>10.3f}{r['busy_med']:>9.0f}"
                  f"{r['missed']:>7}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
