"""Firmware benchmark: cycles (simavr, interrupts off), flash and static RAM of the
sketch, protocol bandwidth, and on-board float32 vs host float64 on the paper's
motion (strapdown simulate --profile paper) run through the simulated board; then the
real board's cases on imperfect chips (the harness's `published` preset: the issue's
offsets, datasheet-typical scale/cross-axis errors and noise) against ideal chips:
accuracy per mode, a gyro absent for 10 s, the magnetometer absent from power-on, a
stuck bus at power-on, and the CPU margin per sample at 40/50/100 Hz with the I2C bus
at its real 400 kHz.

    .venv/bin/python bench/bench_firmware.py [--duration 60] [--skip-basics]
"""
from __future__ import annotations

import argparse
import contextlib
import io as _io
import json
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from strapdown.cli import hil
from strapdown.errors import InputError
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
                  "--rate", str(rate), "--mag-ref", *PAPER_MAG_REF, "--uart-dump", str(dump),
                  "--imu", "ideal"])  # the trajectory's own (paper) noise only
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


def harness(traj: Path, mode: str, rate: int, work: Path, *extra: str):
    """hil_sim directly (the CONFIG frame of `strapdown hil`): rows, decoder, log."""
    d = hil.fw_dir(mode)
    cfg = work / "cfg.bin"
    cfg.write_bytes(sp.config_frame({"mode": mode, "rate_hz": rate,
                                     "mag_ref": [float(v) for v in PAPER_MAG_REF]}))
    dump = work / "uart.bin"
    r = subprocess.run([str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj",
                        str(traj), "--uart-in", str(cfg), "--uart-out", str(dump), *extra],
                       capture_output=True, text=True, check=True)
    rows, dec, conv = hil.decode(dump.read_bytes())
    return rows, dec, conv, r.stderr


def errors(rows, rec):
    """Per-row time, attitude error and tilt (roll/pitch) error, degrees (NaN without q)."""
    t = np.array([r["t"] for r in rows])
    q = np.array([r["q"] for r in rows])
    qt = hil.truth_at(rec, t)
    err = np.full(len(t), np.nan)
    tilt = np.full(len(t), np.nan)
    ok = np.all(np.isfinite(q), axis=1)
    if ok.any():
        from scipy.spatial.transform import Rotation
        err[ok] = hil.quat_angle_deg(q[ok], qt[ok])
        zb = Rotation.from_quat(q[ok][:, [1, 2, 3, 0]]).inv().apply([0, 0, 1.0])
        zt = Rotation.from_quat(qt[ok][:, [1, 2, 3, 0]]).inv().apply([0, 0, 1.0])
        tilt[ok] = np.degrees(np.arccos(np.clip(np.sum(zb * zt, axis=1), -1, 1)))
    return t, err, tilt, ok


def rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


def real_board(a, work: Path) -> None:
    from strapdown import io
    modes = []
    for mode in ("mekf", "ekf"):  # the default image, then the paper's (ekf and ekf_rw)
        try:
            hil.build(mode)
            modes += ["ekf", "ekf_rw"] if mode == "ekf" else [mode]
        except InputError as e:  # an image may not fit the flash: say so, measure the rest
            print(f"{mode} image not measured: {e}\n")
    traj = work / "paper.csv"
    with contextlib.redirect_stdout(_io.StringIO()):
        assert cli(["simulate", "--profile", "paper", "--rate", "200", "--duration",
                    str(a.duration), "-o", str(traj)]) == 0
    rec = io.load(traj)
    print(f"## The real board: paper motion ({a.duration:.0f} s, 50 Hz), truth RMS after 1 s, deg")
    print(f"{'mode':<8}{'ideal':>8}{'published':>11}{'ratio':>7}{'datasheet s1':>14}")
    for mode in modes:
        out = []
        for preset in (["--imu", "ideal"], ["--imu", "published"],
                       ["--imu", "datasheet", "--seed", "1"]):
            rows, dec, conv, log = harness(traj, mode, 50, work, *preset)
            t, err, _, _ = errors(rows, rec)
            out.append(rms(err[t > 1.0]))
        print(f"{mode:<8}{out[0]:>8.2f}{out[1]:>11.2f}{out[1] / out[0]:>7.1f}{out[2]:>14.2f}")
    print()
    print("## Gyro absent 10 s (20-30 s), published chips: error after its return, deg")
    print(f"{'mode':<8}{'rms 30-35 s':>12}{'max 30-35 s':>12}{'rms 35-40 s':>12}{'flagged':>8}")
    for mode in modes:
        rows, dec, conv, log = harness(traj, mode, 50, work, "--nack", "gyr", "20", "30")
        t, err, _, _ = errors(rows, rec)
        st = np.array([r["status"] for r in rows])
        w1, w2 = (t >= 30) & (t < 35), (t >= 35) & (t < 40)
        print(f"{mode:<8}{rms(err[w1]):>12.2f}{np.nanmax(err[w1]):>12.2f}{rms(err[w2]):>12.2f}"
              f"{int(np.sum(st & sp.ST_GYR_ERR != 0)):>8}")
    print()
    print("## Magnetometer absent from power-on, published chips")
    print(f"{'mode':<8}{'samples':>8}{'NaN q':>7}{'roll/pitch rms':>16}")
    for mode in modes:
        rows, dec, conv, log = harness(traj, mode, 50, work, "--absent", "mag")
        t, err, tilt, ok = errors(rows, rec)
        print(f"{mode:<8}{len(rows):>8}{int((~ok).sum()):>7}{rms(tilt[t > 1.0]):>16.2f}")
    print()
    print("## Stuck bus at power-on (a slave holding SDA, 9 clocks to clear), ekf, published")
    short = work / "short.csv"
    with contextlib.redirect_stdout(_io.StringIO()):
        assert cli(["simulate", "--profile", "paper", "--rate", "200", "--duration", "5",
                    "-o", str(short)]) == 0
    rows, dec, conv, log = harness(short, "ekf", 50, work, "--stuck-bus", "9")
    import re
    m = re.search(r"stuck bus cleared at ([\d.]+) s", log)
    t = np.array([r["t"] for r in rows])
    st = np.array([r["status"] for r in rows])
    good = t[(st & (sp.ST_ACC_ERR | sp.ST_GYR_ERR | sp.ST_MAG_ERR)) == 0]
    print(f"bus cleared at {float(m.group(1)) * 1e3:.2f} ms, first complete sample at "
          f"{good[0]:.3f} s after power-on, chips found {conv.hello['chips']:#x}")
    print()
    print("## CPU per sample with the bus at 400 kHz (published chips, 20 s of the paper motion)")
    print(f"{'mode':<8}{'rate':>5}{'awake %':>9}{'CPU ms':>8}{'period':>8}{'margin ms':>10}"
          f"{'bus ms':>8}{'missed':>7}{'step us':>8}")
    seg = work / "seg.csv"
    with contextlib.redirect_stdout(_io.StringIO()):
        assert cli(["simulate", "--profile", "paper", "--rate", "200", "--duration", "20",
                    "-o", str(seg)]) == 0
    for mode in modes:
        for rate in (40, 50, 100):
            rows, dec, conv, log = harness(seg, mode, rate, work)
            aw = float(re.search(r"CPU awake ([\d.]+) %", log).group(1))
            bits = int(re.search(r"(\d+) bit times", log).group(1))
            per = 1e3 / rate
            busy = np.median([r["busy_us"] for r in rows])
            print(f"{mode:<8}{rate:>5}{aw:>9.2f}{aw / 100 * per:>8.2f}{per:>8.1f}"
                  f"{per * (1 - aw / 100):>10.2f}{bits * 2.5e-3 / max(len(rows), 1):>8.2f}"
                  f"{rows[-1]['missed']:>7}{busy:>8.0f}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0, help="paper motion, s (default 60)")
    ap.add_argument("--skip-basics", action="store_true",
                    help="only the real-board cases (not cycles, sizes, agreement)")
    a = ap.parse_args()
    if a.skip_basics:
        with tempfile.TemporaryDirectory() as tmp:
            real_board(a, Path(tmp))
        return 0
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
    print(f"default image (mekf): flash {rep['flash_bytes']} B (target <= 32256), static RAM "
          f"{rep['ram_bytes']} B (target <= 1229), of 32256 / 2048")
    for v in ["paper", "ekf", "ekf_rw", "all"]:
        r = subprocess.run(["make", "-s", "-C", str(REPO), "firmware", f"FW_VARIANT={v}"],
                           capture_output=True, text=True)
        out = (r.stdout + r.stderr).strip().splitlines()
        line = next((ln for ln in out if ln.startswith("flash ") or "overflowed" in ln), out[-1])
        over = re.search(r"overflowed by (\d+) bytes", line)
        if over:  # ld counts from the 32 KB of the chip, the bootloader takes 512 B of it
            line = f"does not link: {int(over.group(1)) + 512} B over 32256"
        print(f"  variant {v:<7} " + line)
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
        print()
        real_board(a, work)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
