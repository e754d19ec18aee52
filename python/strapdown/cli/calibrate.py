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

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.jsonfile import write_json
from ..io import serial_protocol as sp
from ..board import compare as board_cmp
from ..board import firmware as board_fw

POSE_S = 2.0         # seconds averaged per pose
ACK_TIMEOUT_S = 2.0
SEND_TRIES = 3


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


# ---- talking to a board ----------------------------------------------------------------------

class Board:
    """A streaming board on a byte channel (read(n) -> bytes, write(bytes)): decodes,
    keeps the rows and the latest CALIB_ACK, sends a CALIB and checks its ACK."""

    def __init__(self, chan):
        self.chan = chan
        self.dec = sp.Decoder()
        self.conv = sp.SampleConverter()
        self.acks = []

    def poll(self, seconds: float) -> list[dict]:
        rows, t_end = [], time.monotonic() + seconds
        while time.monotonic() < t_end:
            data = self.chan.read(256)
            for fr in self.dec.feed(data):
                r = self.conv.row(fr)
                if r is not None:
                    rows.append(r)
                elif fr.type == sp.CALIB_ACK:
                    self.acks.append(fr.fields)
        return rows

    def current_calib(self) -> dict:
        """The calibration in use (asks with CMD_CALIB when no ACK was seen yet)."""
        for _ in range(SEND_TRIES):
            if self.conv.calib is not None:
                break
            self.chan.write(sp.cmd_frame(sp.CMD_CALIB))
            self.poll(ACK_TIMEOUT_S)
        if self.conv.calib is None:
            raise InputError("the board does not report its calibration (not the Strapdown "
                             "firmware of protocol 2?)")
        return {k: self.conv.calib[k] for k, _ in sp.CAL_FIELDS}

    def send_calib(self, cal: dict, save: bool) -> dict:
        """Sends until an ACK comes; InputError unless it carries the hash of cal."""
        frame = sp.calib_frame(cal, save=save)  # ValueError for what the board would refuse
        want = sp.calib_hash(cal)
        for _ in range(SEND_TRIES):
            n0 = len(self.acks)
            self.chan.write(frame)
            t_end = time.monotonic() + ACK_TIMEOUT_S
            while time.monotonic() < t_end and len(self.acks) == n0:
                self.poll(0.05)
            if len(self.acks) > n0:
                ack = self.acks[-1]
                if ack["result"] != "ok":
                    raise InputError(f"the board refused the calibration ({ack['result']}); "
                                     f"it keeps the one it had")
                if ack["hash"] != want:
                    raise InputError(f"the board acknowledged hash {ack['hash']:04x}, not "
                                     f"{want:04x}: calibration not confirmed")
                return ack
        raise InputError(f"no acknowledgement from the board after {SEND_TRIES} tries "
                         f"(link errors?): calibration not confirmed")


class _Port:
    def __init__(self, port):
        self.port = port

    def read(self, n):
        return self.port.read(max(1, min(n, self.port.in_waiting or 1)))

    def write(self, b):
        self.port.write(b)
        self.port.flush()


def open_board(port: str, baud: int = 115200) -> tuple[Board, object]:
    try:
        import serial
    except ImportError:
        raise InputError("pyserial is needed for --port (pip install pyserial)")
    try:
        s = serial.Serial(port, baud, timeout=0.05)
    except (serial.SerialException, ValueError) as e:
        raise InputError(f"cannot open {port}: {e}")
    b = Board(_Port(s))
    b.poll(2.5)  # opening resets an Uno: HELLO, the 1 s wait, the ACKs, first samples
    if b.conv.hello is None and not b.dec.frames:
        s.close()
        raise InputError(f"{port}: no frames from the board (wrong baud rate or firmware?)")
    return b, s


def collect_pose(rows: list[dict]) -> np.ndarray:
    acc = np.array([r["acc_raw"] for r in rows]) if rows else np.zeros((0, 3))
    gyr = np.array([r["gyr"] for r in rows]) if rows else np.zeros((0, 3))
    from ..calibration import accel
    why = accel.stillness(acc, gyr)
    if why:
        raise InputError(why)
    return accel.pose_mean(acc)


def _mag_calibrated(cal: dict) -> bool:
    d = sp.default_calib()
    return not (np.allclose(cal["mag_offset"], d["mag_offset"]) and
                np.allclose(cal["mag_matrix"], d["mag_matrix"]))


def fit_session(rows: list[dict], windows, cur: dict, model: str = "diag",
                gyro: bool = True) -> tuple[dict, dict, dict | None]:
    """The guided session's rows (the whole stream, turns included) and the still window
    (start, end) of each pose of gyro_matrix.SESSION -> (calibration to send, accelerometer
    fit, gyro fit or None). cur: the calibration the board used while recording (its gyro
    matrix is composed with the fitted one; its magnetometer calibration, when it has one,
    lets the field's directions join the gyro fit)."""
    from ..calibration import accel, gyro_matrix
    tt = np.array([r["t"] for r in rows])
    means, faces, mags = [], [], []
    for (a, b), (name, up) in zip(windows, gyro_matrix.SESSION):
        sel = [r for r, ti in zip(rows, tt) if a <= ti <= b]
        try:
            means.append(collect_pose(sel))
        except InputError as e:
            raise InputError(f"pose {name} up: {e}; nothing sent to the board")
        faces.append(up)
        mags.append(np.mean([r["mag"] for r in sel], axis=0))
    fit = accel.fit(np.array(means), np.array(faces, float), model=model)
    new = dict(cur, acc_offset=fit["acc_offset"], acc_matrix=fit["acc_matrix"])
    gfit = None
    if gyro:
        acc_cal = accel.apply(fit, np.array(means))
        mag = np.array(mags) if _mag_calibrated(cur) else None
        gfit = gyro_matrix.fit(tt, np.array([r["gyr"] for r in rows]), windows, acc_cal, mag)
        new["gyr_matrix"] = gyro_matrix.compose(gfit["gyr_matrix"], cur["gyr_matrix"])
        gfit["gyr_matrix_board"] = new["gyr_matrix"]
    return new, fit, gfit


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


# ---- the simulated board ----------------------------------------------------------------------

def session_poses(pose_s: float, rate: float = 200.0, move_s: float = 1.5):
    """Trajectory (t, R body->NED per sample) of the guided session: each pose of
    gyro_matrix.SESSION held for pose_s + 0.8 s, then a smooth 90-degree tip onto the
    next face (about the body axis the two faces share, eased in and out over move_s);
    returns t, rotations, windows (start, end) of the still part of each pose."""
    from scipy.spatial.transform import Rotation
    from ..calibration import gyro_matrix
    ups = [np.array(up, float) for _, up in gyro_matrix.SESSION]
    r, _ = Rotation.align_vectors([[0, 0, -1.0]], [ups[0]])
    R0 = Rotation.from_euler("z", 0.3) * r  # first face up, some heading
    hold = pose_s + 0.8
    ts = np.arange(0.0, len(ups) * hold + (len(ups) - 1) * move_s, 1.0 / rate)
    windows, Rk, t0 = [], R0, 0.0
    out = [None] * len(ts)
    for k in range(len(ups)):
        windows.append((t0 + 0.5, t0 + hold - 0.3))
        sel = (ts >= t0) & (ts < t0 + hold)
        for i in np.flatnonzero(sel):
            out[i] = Rk
        t0 += hold
        if k + 1 == len(ups):
            break
        u = np.cross(ups[k + 1], ups[k]) * (np.pi / 2)  # body axis: up_k onto up_k+1
        for i in np.flatnonzero((ts >= t0) & (ts < t0 + move_s)):
            s = 0.5 * (1.0 - np.cos(np.pi * (ts[i] - t0) / move_s))
            out[i] = Rk * Rotation.from_rotvec(s * u)
        Rk = Rk * Rotation.from_rotvec(u)
        t0 += move_s
    for i in range(len(ts)):
        if out[i] is None:
            out[i] = Rk
    return ts, Rotation.concatenate(out), windows


SIM_MAG_REF = [20.0, -1.5, 44.0]  # uT NED, the simulated site's field


def _traj_csv(path: Path, t, R, acc_err=None, mag_ref=SIM_MAG_REF):
    """Canonical CSV of a rotation history (noise-free; gyr from the rotation, acc =
    the reaction to gravity as the chip reads it with acc_err = (offset, scale))."""
    from ..recording import Recording, write_csv
    dt = np.diff(t)
    rv = (R[:-1].inv() * R[1:]).as_rotvec() / dt[:, None]
    gyr = np.vstack([rv, rv[-1:]])
    acc = R.inv().apply([0.0, 0.0, -9.80665])
    if acc_err is not None:
        off, scale = acc_err
        acc = acc * np.asarray(scale) + np.asarray(off)
    mag = R.inv().apply(np.asarray(mag_ref, float))
    xyzw = R.as_quat()
    q = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    write_csv(Recording(t, gyr, acc, mag, q_ref=q), path)


def harness_options(mode: str) -> str:
    """The harness's usage text (to see which options this build of it has)."""
    r = subprocess.run([str(board_fw.fw_dir(mode) / "hil_sim")], capture_output=True, text=True)
    return r.stderr


def run_harness(mode: str, traj: Path, uart_in: bytes, work: Path, reset_at: float | None = None,
                imu: str | None = "ideal"):
    """The simulated board (hil_sim of `strapdown hil`) with the PC's bytes uart_in; imu:
    the chips' imperfection preset where the harness has them (ideal: exactly the
    trajectory, to the chips' resolution)."""
    d = board_fw.fw_dir(mode)
    (work / "in.bin").write_bytes(uart_in)
    cmd = [str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj", str(traj),
           "--uart-in", str(work / "in.bin"), "--uart-out", str(work / "out.bin"), "--quiet"]
    if reset_at is not None:
        cmd += ["--reset-at", str(reset_at)]
    if imu is not None and "--imu" in harness_options(mode):
        cmd += ["--imu", imu]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise InputError("simulator failed: " + (r.stderr.strip().splitlines() or ["?"])[-1])
    return (work / "out.bin").read_bytes()


def tilt_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Angle between the estimated and the true body-frame vertical, per row."""
    from scipy.spatial.transform import Rotation
    def down(q):
        return Rotation.from_quat(np.column_stack([q[:, 1:], q[:, :1]])).inv().apply([0, 0, 1.0])
    c = np.clip(np.sum(down(q_est) * down(q_true), axis=1), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def rest_tilt(mode: str, uart_in: bytes, work: Path, acc_err, seconds=5.0, reset_at=None,
              imu="ideal"):
    """Tilt error of the board at a tilted rest pose over the last 1.5 s of each boot;
    returns (errors per boot, frames)."""
    from scipy.spatial.transform import Rotation
    from .. import io
    t = np.arange(0.0, seconds, 1.0 / 200.0)
    R = Rotation.from_euler("ZYX", [0.4, -0.15, 0.3] * np.ones((len(t), 1)))
    traj = work / "rest.csv"
    _traj_csv(traj, t, R, acc_err)
    data = run_harness(mode, traj, uart_in, work, reset_at, imu)
    frames = sp.Decoder().feed(data)
    rows, _, _ = board_cmp.decode(data)
    tt = np.array([r["t"] for r in rows])
    q = np.array([r["q"] for r in rows])
    qt = board_cmp.truth_at(io.load(traj), tt)
    err = tilt_error_deg(q, qt)
    # boots: the time axis continues across a reset (the decoder's base)
    ends = [reset_at, seconds] if reset_at else [seconds]
    out = []
    for k, end in enumerate(ends):
        t_end = tt[0] + end if k == 0 else tt[-1]
        sel = (tt > t_end - 1.5) & (tt <= t_end) & np.isfinite(err)
        out.append(float(np.sqrt(np.mean(err[sel] ** 2))) if sel.any() else float("nan"))
    return out, frames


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
        _traj_csv(traj, t, R, err)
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
