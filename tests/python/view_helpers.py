"""Shared by the view tests: `strapdown view` as a subprocess, its URL, waits."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import time
import urllib.error
import urllib.request
from contextlib import contextmanager

import numpy as np

G = 9.80665
MAG_REF = np.array([17.0, -6.5, -13.9])  # uT, N E D


@contextmanager
def view_server(*args, timeout=60.0):
    """Runs `strapdown view ARGS --http-port 0`; yields (base, token, proc)."""
    cmd = [sys.executable, "-m", "strapdown.cli.main", "view", *map(str, args), "--http-port", "0"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        m = re.search(r"(http://[^/\s]+)/\?token=([0-9a-f]+)", line)
        if not m:
            p.kill()
            raise AssertionError(f"no URL printed: {line!r} {p.stderr.read()}")
        yield m.group(1), m.group(2), p
    finally:
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def get(url, headers=None):
    """(status, body) of a GET."""
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def status(base, token):
    code, body = get(f"{base}/{token}/api/status")
    assert code == 200
    return json.loads(body)


def wait_for(cond, timeout=60.0, what="condition", period=0.05):
    t_end = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what() if callable(what) else what}")
        time.sleep(period)


def turning_log(path, seconds=6.0, rate=100.0, hold=0.0):
    """Canonical CSV (NED, SI, no noise) of a board turning about all axes (yaw
    sweeping through +-180 deg), then `hold` seconds at rest; returns t."""
    from scipy.spatial.transform import Rotation
    t = np.arange(0.0, seconds + hold, 1.0 / rate)
    moving = t < seconds
    w = np.column_stack([0.5 * np.sin(1.1 * t), 0.4 * np.sin(0.8 * t + 1.0),
                         1.6 + 0.3 * np.cos(0.9 * t)]) * moving[:, None]
    rots = [Rotation.from_euler("ZYX", [0.3, 0.2, -0.1])]
    for k in range(1, len(t)):
        rots.append(rots[-1] * Rotation.from_rotvec(0.5 * (w[k - 1] + w[k]) / rate))
    R = Rotation.concatenate(rots)
    acc = R.inv().apply([0.0, 0.0, -G])
    mag = R.inv().apply(MAG_REF)
    cols = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z"
    np.savetxt(path, np.column_stack([t, w, acc, mag]), delimiter=",", header=cols, comments="",
               fmt="%.10g")
    return t


def host_angles(path, filt="mekf"):  # the replay source's default
    """What the replay source sends for a log: the host estimate and its ZYX angles."""
    from strapdown import attitude, io
    from strapdown.attitude import core
    rec = io.load(str(path))
    inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame="ned")
    q = attitude.run(inp, [filt])[filt].q
    return q, np.degrees(core.core("float64").quat_to_euler(np.ascontiguousarray(q)))


def hil_capture(workdir, seconds=4.0, rate=50, mode="ekf", extra=()):
    """(trajectory, UART bytes) of `strapdown hil` on a turning log: the simulated
    board's stream, deterministic (the same run as `strapdown view --hil` makes); `extra`:
    more `strapdown hil` options (e.g. a calibration sent to the board)."""
    import shutil

    from strapdown.board import firmware as board_fw
    from strapdown.cli.main import main
    if shutil.which("avr-gcc") is None:
        raise AssertionError("avr-gcc not installed (make sysdeps)")
    board_fw.build(mode)
    traj = workdir / "traj.csv"
    turning_log(traj, seconds=seconds, rate=200.0)
    dump = workdir / "uart.bin"
    assert main(["hil", str(traj), "-o", str(workdir / "h.csv"), "--mode", mode, "--rate", str(rate),
                 "--uart-dump", str(dump), "--no-build", *map(str, extra)]) == 0
    return traj, dump.read_bytes()
