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

from strapdown.board import compare as board_cmp
from strapdown.board import firmware as board_fw
from strapdown.errors import InputError
from strapdown.cli.main import main as cli
from strapdown.io import serial_protocol as sp

REPO = Path(__file__).resolve().parents[1]
F_CPU = 16e6
PAPER_MAG_REF = ["17.01406", "-6.55404", "-13.87684"]  # the simulator's default (uT, N E D)
TARGETS = {"ekf_step": 60000, "ekf_rw_step": 160000}
# mekf: the issue bounds its worst case at 50 Hz, so its maximum is checked
TARGETS_MAX = {"mekf_step": 160000, "mekf_steady": 160000, "mekf_drift": 160000}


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
    rows, dec, conv = board_cmp.decode(dump.read_bytes())
    from strapdown import io
    rec = io.load(traj)
    params = {} if mode == "mekf" else board_cmp.host_params(conv.config)
    res = board_cmp.compare(rows, mode, "ned", np.array(PAPER_MAG_REF, float), "balanced", params,
                      rec, 0.0)
    busy = np.array([r["busy_us"] for r in rows])
    res.update(busy_med=float(np.median(busy)), busy_max=int(busy.max()),
               missed=int(rows[-1]["missed"]), frames=dec.stats()["frames"],
               dropped=dec.stats()["dropped"])
    return res


def harness(traj: Path, mode: str, rate: int, work: Path, *extra: str, eeprom: Path | None = None,
            uart_in: bytes | None = None):
    """hil_sim directly (the CONFIG frame of `strapdown hil`, or uart_in): rows, decoder,
    converter, log. eeprom: the board's EEPROM image (read at power-on, written back)."""
    cfg = work / "cfg.bin"
    cfg.write_bytes(uart_in if uart_in is not None else
                    sp.config_frame({"mode": mode, "rate_hz": rate,
                                     "mag_ref": [float(v) for v in PAPER_MAG_REF]}))
    dump = work / "uart.bin"
    ee = ["--eeprom", str(eeprom)] if eeprom is not None else []
    r = subprocess.run(board_fw.harness_cmd(mode, traj, cfg, dump, *ee, *extra),
                       capture_output=True, text=True, check=True)
    rows, dec, conv = board_cmp.decode(dump.read_bytes())
    return rows, dec, conv, r.stderr


def magcal_motion(path: Path, seed: int = 7, seconds: float = 60.0, rate: float = 200.0) -> None:
    """A user turning the board slowly through all orientations for `strapdown magcal`:
    a smooth path through random attitudes (2 s apart, so |acc| stays near g)."""
    from scipy.spatial.transform import Rotation, Slerp
    from strapdown.board import session as C
    keys_t = np.arange(0.0, seconds + 2.0, 2.0)
    keys = Rotation.random(len(keys_t), random_state=seed)
    t = np.arange(0.0, seconds, 1.0 / rate)
    C.traj_csv(path, t, Slerp(keys_t, keys)(t), mag_ref=[float(v) for v in PAPER_MAG_REF])


def calibrate_board(work: Path, chips: list[str], tag: str, model: str = "diag") -> tuple[Path, dict]:
    """The README's once-per-board calibration, run against the simulated board as a user
    runs it (no value taken from the harness): `strapdown calibrate accel`'s seven poses and
    quarter turns in raw mode, its fits (accelerometer; gyro matrix from the turns), sent and saved; `strapdown magcal` on a slow tumble (fit, mounting
    from the calibrated accelerometer), sent and saved. Returns the EEPROM image the board
    keeps and the calibration it holds. model: calibrate accel --model (diag, its default;
    full: the 3x3, for a board set squarely on each face, as the simulated poses are)."""
    from scipy.spatial.transform import Rotation
    from strapdown.board import session as C
    from strapdown.calibration import magcal
    from strapdown.cli.calibrate import POSE_S
    ee = work / f"eeprom_{tag}.bin"
    ee.unlink(missing_ok=True)
    raw_cfg = sp.config_frame({"mode": "raw", "rate_hz": 50})
    # 1. the guided session of still poses and quarter turns (the procedure's own
    # trajectory and pose windows): accelerometer offset/scale and the gyro matrix
    t, R, windows = C.session_poses(POSE_S)
    poses = work / "poses.csv"
    C.traj_csv(poses, t, R, mag_ref=[float(v) for v in PAPER_MAG_REF])
    rows, _, conv, _ = harness(poses, "ekf", 50, work, *chips, eeprom=ee, uart_in=raw_cfg)
    cur = {k: conv.calib[k] for k, _ in sp.CAL_FIELDS}
    cal, fit, gfit = C.fit_session(rows, windows, cur, model)
    # 2. the magnetometer, with the accelerometer calibration saved on the board
    tumble = work / "tumble.csv"
    magcal_motion(tumble)
    rows, _, conv, _ = harness(tumble, "ekf", 50, work, *chips, eeprom=ee,
                               uart_in=sp.calib_frame(cal, save=True) + raw_cfg)
    assert conv.calib["hash"] == sp.calib_hash(cal), "accelerometer calibration not acknowledged"
    acc = np.array([r["acc"] for r in rows])
    mraw = np.array([r["mag_raw"] for r in rows])
    mc = magcal.fit(mraw, field_uT=float(np.linalg.norm(np.array(PAPER_MAG_REF, float))))
    mc = magcal.align(mc, acc, mraw)
    cal = dict(cal, mag_offset=[float(v) for v in mc.hard_iron],
               mag_matrix=[float(v) for v in mc.matrix.ravel()])
    # 3. sent and saved (a short still run); from now on every power-on loads it
    still = work / "still.csv"
    C.traj_csv(still, np.arange(0, 2.0, 0.005), Rotation.identity(400),
                mag_ref=[float(v) for v in PAPER_MAG_REF])
    rows, _, conv, _ = harness(still, "ekf", 50, work, *chips, eeprom=ee,
                               uart_in=sp.calib_frame(cal, save=True) + raw_cfg)
    assert conv.calib["hash"] == sp.calib_hash(cal), "calibration not acknowledged"
    info = {"acc_offset": fit["acc_offset"], "acc_scale": np.diag(np.reshape(fit["acc_matrix"],
                                                                             (3, 3))),
            "gyr_matrix": np.reshape(cal["gyr_matrix"], (3, 3)), "gyr_residual": gfit["residual_deg_after"],
            "mag_rotation_deg": mc.quality.get("rotation_deg", float("nan")),
            "mag_residual_pct": mc.quality["norm_residual_pct"], "hash": sp.calib_hash(cal)}
    return ee, info


def powered_on(traj: Path, mode: str, rate: int, work: Path, ee: Path | None, want_hash, *extra):
    """A power-on of the board (its EEPROM image copied, so runs do not see each other):
    the CONFIG frame only; checks the calibration in use came from the EEPROM."""
    img = None
    if ee is not None:
        img = work / "eeprom_run.bin"
        img.write_bytes(ee.read_bytes())
    rows, dec, conv, log = harness(traj, mode, rate, work, *extra, eeprom=img)
    if ee is not None:
        assert conv.calib["source"] == "eeprom" and conv.calib["hash"] == want_hash, conv.calib
    return rows, dec, conv, log


def errors(rows, rec):
    """Per-row time, attitude error and tilt (roll/pitch) error, degrees (NaN without q)."""
    t = np.array([r["t"] for r in rows])
    q = np.array([r["q"] for r in rows])
    qt = board_cmp.truth_at(rec, t)
    err = np.full(len(t), np.nan)
    tilt = np.full(len(t), np.nan)
    ok = np.all(np.isfinite(q), axis=1)
    if ok.any():
        from scipy.spatial.transform import Rotation
        err[ok] = board_cmp.quat_angle_deg(q[ok], qt[ok])
        zb = Rotation.from_quat(q[ok][:, [1, 2, 3, 0]]).inv().apply([0, 0, 1.0])
        zt = Rotation.from_quat(qt[ok][:, [1, 2, 3, 0]]).inv().apply([0, 0, 1.0])
        tilt[ok] = np.degrees(np.arccos(np.clip(np.sum(zb * zt, axis=1), -1, 1)))
    return t, err, tilt, ok


def rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


def limits(kept: dict, modes: list, rec) -> None:
    """What is left between the calibrated published board and the ideal one: each error
    of the published board's samples moved alone onto the ideal board's samples (the
    gyro's sensitivity and cross-axis as the 3x3 fitted between the two boards' gyros;
    the calibrated accelerometer and magnetometer as they are), the same C filter rerun on
    the host (float64)."""
    mag = np.array(PAPER_MAG_REF, float)
    print("## What limits the calibrated published board: one error at a time on the ideal "
          "board's samples, host float64, truth RMS after 1 s, deg")

    def arr(rows, k):
        return np.array([r[k] for r in rows])

    def host(mode, t, g, acc, m):
        q = board_cmp.host_run(mode, t, g, acc, m, "ned", mag, "balanced", {})
        e = board_cmp.quat_angle_deg(q, board_cmp.truth_at(rec, t))
        return rms(e[t > 1.0])

    print(f"{'mode':<8}{'ideal':>8}{'+ gyro scale/cross':>20}{'+ acc, mag':>12}")
    for mode in modes:
        if (mode, "ideal") not in kept or mode == "mekf":
            continue
        ri, rp = kept[mode, "ideal"], kept[mode, "published"]
        t, g, acc, m = arr(ri, "t"), arr(ri, "gyr"), arr(ri, "acc"), arr(ri, "mag")
        tp = arr(rp, "t")

        def at(x):  # the published board's samples at the ideal board's times
            return np.column_stack([np.interp(t, tp, x[:, i]) for i in range(3)])
        gp, ap, mp = at(arr(rp, "gyr")), at(arr(rp, "acc")), at(arr(rp, "mag"))
        X = np.column_stack([np.ones(len(t)), g])  # gp - g = offset + S g + noise
        S = np.linalg.lstsq(X, gp - g, rcond=None)[0][1:].T
        print(f"{mode:<8}{host(mode, t, g, acc, m):>8.2f}{host(mode, t, g + g @ S.T, acc, m):>20.2f}"
              f"{host(mode, t, g, ap, mp):>12.2f}   (gyro 3x3 - I: diagonal "
              f"{' '.join(f'{100 * v:+.2f}' for v in np.diag(S))} %, largest cross-axis "
              f"{100 * np.abs(S - np.diag(np.diag(S))).max():.2f} %)")


def real_board(a, work: Path) -> None:
    from strapdown import io
    modes = []
    for mode in ("mekf", "ekf"):  # the default image, then the paper's (ekf and ekf_rw)
        try:
            board_fw.build(mode)
            modes += ["ekf", "ekf_rw"] if mode == "ekf" else [mode]
        except InputError as e:  # an image may not fit the flash: say so, measure the rest
            print(f"{mode} image not measured: {e}\n")
    traj = work / "paper.csv"
    with contextlib.redirect_stdout(_io.StringIO()):
        assert cli(["simulate", "--profile", a.profile, "--rate", "200", "--duration",
                    str(a.duration), "--seed", str(a.motion_seed), "-o", str(traj)]) == 0
    rec = io.load(traj)
    pub = ["--imu", "published", "--seed", str(a.chip_seed)]
    dsh = ["--imu", "datasheet", "--seed", str(a.chip_seed)]
    print(f"## Calibration of the simulated board, as the README has a user do it once "
          f"(published chips, seed {a.chip_seed})")
    cals = {}
    for name, chips, model in (("published", pub, "diag"), ("published full", pub, "full"),
                               ("datasheet", dsh, "diag")):
        ee, info = calibrate_board(work, chips, name.replace(" ", "_"), model)
        cals[name] = (ee, info)
        print(f"{name:<15} calibrate accel --model {model}: offset {' '.join(f'{v:7.4f}' for v in info['acc_offset'])}"
              f" m/s^2, scale {' '.join(f'{v:6.4f}' for v in info['acc_scale'])}; magcal: "
              f"mounting {info['mag_rotation_deg']:.2f} deg, norm residual "
              f"{info['mag_residual_pct']:.2f} %; stored in EEPROM, hash {info['hash']:04x}")
        Gm = info["gyr_matrix"]
        print(f"{'':<15} gyro matrix - I: diagonal {' '.join(f'{100 * (v - 1):+.2f}' for v in np.diag(Gm))} %, "
              f"largest cross-axis {100 * np.abs(Gm - np.diag(np.diag(Gm))).max():.2f} %, turn "
              f"residual {info['gyr_residual']:.2f} deg")
    print()

    def run(mode, chips, cal, *extra):
        ee, info = cals[cal] if cal else (None, None)
        return powered_on(traj, mode, 50, work, ee, info and info["hash"], *chips, *extra)

    print(f"## The real board: {a.profile} motion ({a.duration:.0f} s, 50 Hz), truth RMS after "
          f"1 s, deg (uncal: no calibration stored; cal: calibrate accel (with its gyro matrix) + magcal in EEPROM; "
          f"cal full: the same with calibrate accel --model full; all with the board's "
          f"start-up gyro calibration)")
    print(f"{'mode':<8}{'ideal':>8}{'pub uncal':>10}{'ratio':>7}{'pub cal':>9}{'ratio':>7}"
          f"{'pub cal full':>13}{'ratio':>7}{'ds uncal':>10}{'ds cal':>8}")
    kept = {}
    for mode in modes:
        out = []
        for chips, cal in ((["--imu", "ideal"], None), (pub, None), (pub, "published"),
                           (pub, "published full"), (dsh, None), (dsh, "datasheet")):
            rows, dec, conv, log = run(mode, chips, cal)
            t, err, _, _ = errors(rows, rec)
            out.append(rms(err[t > 1.0]))
            if chips[1] == "ideal" or cal == "published":
                kept[mode, chips[1]] = rows
        print(f"{mode:<8}{out[0]:>8.2f}{out[1]:>10.2f}{out[1] / out[0]:>7.1f}{out[2]:>9.2f}"
              f"{out[2] / out[0]:>7.2f}{out[3]:>13.2f}{out[3] / out[0]:>7.2f}{out[4]:>10.2f}"
              f"{out[5]:>8.2f}")
    print()
    limits(kept, modes, rec)
    print()
    print("## Gyro absent 10 s (20-30 s), published chips: error after its return, deg")
    print(f"{'mode':<8}{'cal':>6}{'max 20-30 s':>12}{'rms 30-35 s':>12}{'max 30-35 s':>12}"
          f"{'<= 3 deg after':>15}{'max 35-40 s':>12}{'flagged':>8}")
    for mode in modes:
        for cal in (None, "published"):
            rows, dec, conv, log = run(mode, pub, cal, "--nack", "gyr", "20", "30")
            t, err, _, _ = errors(rows, rec)
            st = np.array([r["status"] for r in rows])
            w0, w1, w2 = (t >= 20) & (t < 30), (t >= 30) & (t < 35), (t >= 35) & (t < 40)
            # the time from the return after which the error stays within 3 deg
            late = np.flatnonzero((t >= 30) & ~(err <= 3.0))
            settle = f"{t[late[-1]] - 30:.2f} s" if len(late) else "0 s"
            print(f"{mode:<8}{'yes' if cal else 'no':>6}{np.nanmax(err[w0]):>12.2f}{rms(err[w1]):>12.2f}"
                  f"{np.nanmax(err[w1]):>12.2f}{settle:>15}{np.nanmax(err[w2]):>12.2f}"
                  f"{int(np.sum(st & sp.ST_GYR_ERR != 0)):>8}")
    print()
    print("## Magnetometer absent from power-on, published chips")
    print(f"{'mode':<8}{'cal':>6}{'samples':>8}{'NaN q':>7}{'roll/pitch rms':>16}")
    for mode in modes:
        for cal in (None, "published"):
            rows, dec, conv, log = run(mode, pub, cal, "--absent", "mag")
            t, err, tilt, ok = errors(rows, rec)
            print(f"{mode:<8}{'yes' if cal else 'no':>6}{len(rows):>8}{int((~ok).sum()):>7}"
                  f"{rms(tilt[t > 1.0]):>16.2f}")
    print()
    if a.accuracy_only:
        return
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
    ap.add_argument("--accuracy-only", action="store_true",
                    help="with --skip-basics: the accuracy and fault cases only (no bus, no CPU)")
    ap.add_argument("--chip-seed", type=int, default=1,
                    help="the simulated chips' draw (hil_sim --seed; default 1, the reported one)")
    ap.add_argument("--profile", default="paper",
                    help="motion (strapdown simulate --profile; default paper, the reported one)")
    ap.add_argument("--motion-seed", type=int, default=0,
                    help="strapdown simulate --seed (default 0, the reported one)")
    a = ap.parse_args()
    if a.skip_basics:
        with tempfile.TemporaryDirectory() as tmp:
            real_board(a, Path(tmp))
        return 0
    rep = report()
    sec = rep["sections"]
    print("## Cycles on the ATmega328P (simavr, interrupts off, median of the bench ELF)")
    print(f"{'section':<20}{'cycles':>10}{'max':>10}{'ms @16MHz':>11}{'max rate Hz':>12}  target")
    for name in ["triad", "ekf_step", "ekf_rw_step", "mekf_step", "mekf_steady", "mekf_drift",
                 "ekf_predict", "ekf_update",
                 "ekf_rw_predict", "ekf_rw_update", "kin_transition",
                 "triad_dcm", "dcm_to_quat", "quat_normalize",
                 "fp_mul", "fp_add", "fp_div", "fp_sqrt"]:
        s = sec[name]
        tgt, v, what = TARGETS.get(name), s["median"], ""
        if name in TARGETS_MAX:
            tgt, v, what = TARGETS_MAX[name], s["max"], "max "
        mark = "" if tgt is None else f"{what}<= {tgt}: {'met' if v <= tgt else 'NOT met'}"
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
