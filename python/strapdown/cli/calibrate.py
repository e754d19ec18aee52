"""strapdown calibrate accel: the accelerometer's offset and scale and the gyro's matrix
from one guided session of still poses, sent to the board.

With --port the board streams (any mode) and you are asked for seven poses
(gyro_matrix.SESSION: each face up once, each reached from the last by a quarter turn,
ending on -z again), holding each still; the board is read throughout, turns included.
Each pose is checked for stillness and averaged; offset and scale are fitted
(strapdown.calibration.accel), and the gyro matrix from the turns (strapdown.calibration.
gyro_matrix: the integrated rates must turn gravity's direction, and the field's when the
board's magnetometer is calibrated, from one pose into the next). Both are sent in a CALIB
frame (saved in EEPROM unless --no-save) that keeps the board's gyro offsets and
magnetometer calibration; the board's CALIB_ACK must carry the hash of what was sent.
--no-gyro fits the accelerometer only. With --hil the same runs on the simulated board:
the poses are a generated trajectory, then a second run at a tilted rest pose sends the
calibration, resets the board, and reports the tilt error before and after. Any failure
(not still, too few positions or turns, moves that do not determine the matrix, singular
fit, no or wrong ACK) is a one-line error and nothing is sent, or what was sent is
reported as not confirmed.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.jsonfile import write_json
from ..io import serial_protocol as sp
from ..board import compare as board_cmp
from ..board import firmware as board_fw
from ..board.link import Board, open_board
from ..board.session import (SIM_MAG_REF, fit_session, rest_tilt, run_harness, session_poses,
                             traj_csv)

POSE_S = 2.0         # seconds averaged per pose


def add_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="calibrate the board's sensors and send the result to it",
                       description=__doc__.split("\n\n")[0])
    what = p.add_subparsers(dest="sensor", metavar="SENSOR", required=True)
    a = what.add_parser("accel", help="accelerometer offset and scale, and the gyro matrix, "
                                      "from seven still poses",
                        description=__doc__.split("\n\n")[1])
    src = a.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help="serial port of the board, e.g. /dev/ttyACM0")
    src.add_argument("--hil", action="store_true", help="the simulated board (simavr)")
    a.add_argument("--baud", type=int, default=115200)
    a.add_argument("--model", choices=["diag", "full"], default="diag",
                   help="diag: offset + per-axis scale (default); full: offset + 3x3 "
                        "(cross-axis, misalignment; the faces must sit squarely)")
    a.add_argument("--pose-s", type=float, default=POSE_S, help=f"seconds per pose (default {POSE_S})")
    a.add_argument("--no-gyro", action="store_true",
                   help="fit the accelerometer only (the board keeps its gyro matrix)")
    a.add_argument("--no-save", action="store_true", help="apply on the board without storing in EEPROM")
    a.add_argument("-o", "--output", help="also write the calibration as JSON")
    a.add_argument("--sim-acc-offset", nargs=3, type=float, metavar=("X", "Y", "Z"), default=None,
                   help="--hil: add this offset (m/s^2) to what the simulated accelerometer reads")
    a.add_argument("--sim-acc-scale", nargs=3, type=float, metavar=("X", "Y", "Z"), default=None,
                   help="--hil: per-axis sensitivity of the simulated accelerometer (1 = datasheet)")
    a.add_argument("--mode", choices=["ekf", "ekf_rw", "mekf"], default="ekf",
                   help="--hil: board mode of the verification run (default ekf)")
    a.add_argument("--imu", default="published",
                   help="--hil: the simulated chips' imperfections where the harness has them "
                        "(ideal, published: a real board's offsets, datasheet; default published)")
    p.set_defaults(func=run)


def _wait_enter(board: Board, rows: list) -> None:
    """Reads the board while waiting for Enter: the turn to the next pose is recorded."""
    import threading
    done = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.readline(), done.set()), daemon=True).start()
    while not done.is_set():
        rows += board.poll(0.05)


def accel_from_port(args) -> int:
    from ..calibration import gyro_matrix
    board, s = open_board(args.port, args.baud)
    with s:
        cur = board.current_calib()
        rows, windows = [], []
        n = len(gyro_matrix.SESSION)
        for k, (name, up) in enumerate(gyro_matrix.SESSION):
            how = "put the board" if k == 0 else "tip the board (a quarter turn) onto the face with"
            print(f"{how} its {name} axis up, hold it still and press Enter ({k + 1}/{n})",
                  file=sys.stderr)
            _wait_enter(board, rows)
            rows += board.poll(0.3)  # settle
            pose = board.poll(args.pose_s)
            if not pose:
                raise InputError(f"pose {name} up: no samples from the board; nothing sent")
            windows.append((pose[0]["t"], pose[-1]["t"]))
            rows += pose
        new, fit, gfit = fit_session(rows, windows, cur, args.model, gyro=not args.no_gyro)
        ack = board.send_calib(new, save=not args.no_save)
    report(fit, ack, args, gfit)
    return 0


def accel_from_hil(args) -> int:
    board_fw.build(args.mode)
    off = np.array(args.sim_acc_offset if args.sim_acc_offset else [0.0, 0.0, 0.0])
    scale = np.array(args.sim_acc_scale if args.sim_acc_scale else [1.0, 1.0, 1.0])
    if not (np.all(np.isfinite(off)) and np.all(np.isfinite(scale)) and np.all(scale > 0)):
        raise InputError("--sim-acc-offset/--sim-acc-scale must be finite (scales > 0)")
    err = (off, scale)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        t, R, windows = session_poses(args.pose_s)
        traj = work / "poses.csv"
        traj_csv(traj, t, R, err)
        data = run_harness("raw", traj, sp.config_frame({"mode": "raw", "rate_hz": 50}), work,
                           imu=args.imu)
        rows, _, conv = board_cmp.decode(data)
        if not rows:
            raise InputError("the simulated board sent no samples")
        cur = (conv.calib and {k: conv.calib[k] for k, _ in sp.CAL_FIELDS}) or sp.default_calib()
        new, fit, gfit = fit_session(rows, windows, cur, args.model, gyro=not args.no_gyro)
        cfg = {"mode": args.mode, "rate_hz": 50, "save": 1, "mag_ref": SIM_MAG_REF}
        before, _ = rest_tilt(args.mode, sp.config_frame(dict(cfg, save=0)), work, err, imu=args.imu)
        uart_in = sp.calib_frame(new, save=not args.no_save) + sp.config_frame(cfg)
        after, frames = rest_tilt(args.mode, uart_in, work, err, seconds=7.0, reset_at=3.5,
                                  imu=args.imu)
    acks = [f.fields for f in frames if f.type == sp.CALIB_ACK]
    want = sp.calib_hash(new)
    if not acks or acks[0]["result"] != "ok" or acks[0]["hash"] != want:
        raise InputError(f"the simulated board did not confirm the calibration "
                         f"({acks[0]['result'] if acks else 'no ACK'})")
    report(fit, acks[0], args, gfit)
    print(f"  tilt error at rest: {before[0]:.3f} deg before, {after[0]:.3f} deg after; "
          f"after a reset (calibration from {acks[-1]['source']}): {after[-1]:.3f} deg")
    if not args.no_save and acks[-1]["source"] != "eeprom":
        raise InputError("the calibration did not survive the reset (EEPROM)")
    return 0


def report(fit: dict, ack: dict, args, gfit: dict | None = None) -> None:
    b = fit["acc_offset"]
    A = np.reshape(fit["acc_matrix"], (3, 3))
    print(f"strapdown calibrate accel: {fit['poses']} poses, model {fit['model']}, residual "
          f"{fit['residual_rms']:.4f} m/s^2 RMS (|g| error {fit['norm_error_before']:.3f} -> "
          f"{fit['norm_error_after']:.4f} m/s^2)")
    print(f"  offset {' '.join(f'{v:8.4f}' for v in b)} m/s^2")
    for i, row in enumerate(A):
        print(f"  {'matrix' if i == 0 else '      '} {' '.join(f'{v:8.5f}' for v in row)}")
    if gfit is not None:
        print(f"  gyro matrix from {gfit['turns']} turns ({'gravity and field' if gfit['used_mag'] else 'gravity'}"
              f" directions, condition {gfit['condition']:.1f}): residual "
              f"{gfit['residual_deg_before']:.2f} -> {gfit['residual_deg_after']:.3f} deg RMS")
        for i, row in enumerate(np.reshape(gfit["gyr_matrix_board"], (3, 3))):
            print(f"  {'gyro  ' if i == 0 else '      '} {' '.join(f'{v:8.5f}' for v in row)}")
    else:
        print("  gyro matrix: kept (--no-gyro)")
    print(f"  board: calibration {ack['hash']:04x} acknowledged, source {ack['source']}"
          f"{'' if args.no_save else ', saved in EEPROM'}")
    if args.output:
        write_json(args.output, {"format": "strapdown-accelcal", "version": 2,
                                 "units": "m/s^2, rad/s",
                                 "formula": "calibrated = acc_matrix @ (raw - acc_offset); "
                                            "gyr = gyr_matrix @ (raw - offset)",
                                 "hash": f"{ack['hash']:04x}", **fit,
                                 **({"gyro": gfit} if gfit is not None else {})})
        print(f"  -> {args.output}")


def run(args) -> int:
    if not args.pose_s >= 0.5:
        raise InputError("--pose-s must be at least 0.5 s")
    if args.hil:
        return accel_from_hil(args)
    return accel_from_port(args)
