"""The guided calibration session of `strapdown calibrate accel` as a library: the pose
means, the fits from the session's rows (accelerometer, gyro matrix), and the simulated
session (its trajectory, the harness run, the tilt at rest) that the command's --hil, the
tests and bench/bench_firmware.py share."""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from ..constants import G0
from ..errors import InputError
from ..io import serial_protocol as sp
from . import compare as board_cmp
from . import firmware as board_fw


def collect_pose(rows: list[dict]) -> np.ndarray:
    acc = np.array([r["acc_raw"] for r in rows]) if rows else np.zeros((0, 3))
    gyr = np.array([r["gyr"] for r in rows]) if rows else np.zeros((0, 3))
    from ..calibration import accel
    why = accel.stillness(acc, gyr)
    if why:
        raise InputError(why)
    return accel.pose_mean(acc)


def mag_calibrated(cal: dict) -> bool:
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
        mag = np.array(mags) if mag_calibrated(cur) else None
        gfit = gyro_matrix.fit(tt, np.array([r["gyr"] for r in rows]), windows, acc_cal, mag)
        new["gyr_matrix"] = gyro_matrix.compose(gfit["gyr_matrix"], cur["gyr_matrix"])
        gfit["gyr_matrix_board"] = new["gyr_matrix"]
    return new, fit, gfit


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


def traj_csv(path: Path, t, R, acc_err=None, mag_ref=SIM_MAG_REF):
    """Canonical CSV of a rotation history (noise-free; gyr from the rotation, acc =
    the reaction to gravity as the chip reads it with acc_err = (offset, scale))."""
    from ..recording import Recording, write_csv
    dt = np.diff(t)
    rv = (R[:-1].inv() * R[1:]).as_rotvec() / dt[:, None]
    gyr = np.vstack([rv, rv[-1:]])
    acc = R.inv().apply([0.0, 0.0, -G0])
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
    (work / "in.bin").write_bytes(uart_in)
    cmd = board_fw.harness_cmd(mode, traj, work / "in.bin", work / "out.bin", "--quiet")
    if reset_at is not None:
        cmd += ["--reset-at", str(reset_at)]
    if imu is not None and "--imu" in harness_options(mode):
        cmd += ["--imu", imu]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise board_fw.harness_failed(r.stderr)
    return (work / "out.bin").read_bytes()


def tilt_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Angle between the estimated and the true vertical, per row: the BROAD inclination
    error (analysis.evaluate)."""
    from ..analysis.evaluate import error_angles
    return np.degrees(error_angles(q_est, q_true)["inclination"])


def rest_tilt(mode: str, uart_in: bytes, work: Path, acc_err, seconds=5.0, reset_at=None,
              imu="ideal"):
    """Tilt error of the board at a tilted rest pose over the last 1.5 s of each boot;
    returns (errors per boot, frames)."""
    from scipy.spatial.transform import Rotation
    from .. import io
    t = np.arange(0.0, seconds, 1.0 / 200.0)
    R = Rotation.from_euler("ZYX", [0.4, -0.15, 0.3] * np.ones((len(t), 1)))
    traj = work / "rest.csv"
    traj_csv(traj, t, R, acc_err)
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
