"""The gyro matrix on the simulated board (simavr): `strapdown calibrate accel --hil`
recovers the simulated ITG-3200's sensitivity and cross-axis errors from the guided
session (the harness's drawn matrix is read only here, to check the result), and the
board applies the matrix it holds to the rates its filter integrates.

Mutants tried: the fit's rate multiplied by G^T instead of G (gyro_matrix._Turns) fails
test_calibrate_accel_recovers_the_gyro_matrix; to_si without the gyro matrix
(strapdown_imu.ino) fails test_board_applies_the_gyro_matrix."""
import json
import subprocess

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strapdown.board import compare as board_cmp
from strapdown.board import firmware as board_fw
from strapdown.board import session as C
from strapdown.cli.main import main
from strapdown.io import serial_protocol as sp


def harness_gyro_truth(imu="published") -> np.ndarray:
    """The inverse of the simulated gyro's body-frame sensitivity matrix: what G must be."""
    r = subprocess.run([str(board_fw.fw_dir("ekf") / "hil_sim"), "--print-gyro-sens", "--imu", imu],
                       capture_output=True, text=True, check=True)
    return np.linalg.inv(np.reshape(json.loads(r.stdout), (3, 3)))


@pytest.mark.parametrize("model,tol", [("full", 1.5e-3), ("diag", 3e-3)])
def test_calibrate_accel_recovers_the_gyro_matrix(tmp_path, built, capsys, model, tol):
    """Published chips (sensitivity +-2 %, cross-axis +-0.7 % typical): the fitted matrix
    is the harness's to 0.15 % with the accelerometer's full 3x3 (the simulated faces are
    square), 0.3 % with the default diag (the gyro is aligned to the accelerometer's axes,
    whose 0.3 % cross-axis that model leaves in); the identity and the transpose are
    0.6-0.9 % off. Stored in EEPROM with the rest (the reset reloads its hash)."""
    G = harness_gyro_truth()
    out = tmp_path / "cal.json"
    rc = main(["calibrate", "accel", "--hil", "--imu", "published", "--model", model, "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "calibration from eeprom" in text
    fit = json.loads(out.read_text())["gyro"]
    Gf = np.reshape(fit["gyr_matrix_board"], (3, 3))
    assert fit["turns"] == 6 and not fit["used_mag"]
    assert np.abs(Gf - G).max() < tol, Gf - G
    assert np.abs(np.eye(3) - G).max() > 2 * tol and np.abs(Gf.T - G).max() > 2 * tol


def _yaw_turn(tmp_path, cal: dict) -> float:
    """Heading change the board reports (mekf, magnetometer absent: heading from the gyro
    alone) for a 90 deg turn about the vertical, with calibration cal sent first."""
    t = np.arange(0.0, 7.0, 1 / 200.0)
    s = np.clip((t - 3.0) / 2.0, 0.0, 1.0)
    yaw = 0.2 + (np.pi / 2) * 0.5 * (1 - np.cos(np.pi * s))
    traj = tmp_path / "yaw.csv"
    C.traj_csv(traj, t, Rotation.from_euler("z", yaw[:, None]))
    d = board_fw.fw_dir("mekf")
    (tmp_path / "in.bin").write_bytes(sp.calib_frame(cal) + sp.config_frame(
        {"mode": "mekf", "rate_hz": 50, "mag_ref": C.SIM_MAG_REF}))
    subprocess.run([str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj",
                    str(traj), "--uart-in", str(tmp_path / "in.bin"), "--uart-out",
                    str(tmp_path / "out.bin"), "--imu", "ideal", "--absent", "mag", "--quiet"],
                   check=True, capture_output=True)
    rows, _, conv = board_cmp.decode((tmp_path / "out.bin").read_bytes())
    assert conv.calib["hash"] == sp.calib_hash(cal)
    tt = np.array([r["t"] for r in rows])
    q = np.array([r["q"] for r in rows])
    psi = Rotation.from_quat(np.column_stack([q[:, 1:], q[:, :1]])).as_euler("ZYX")[:, 0]
    return float(np.degrees(np.mean(psi[tt > 6.0]) - np.mean(psi[(tt > 2.0) & (tt < 2.9)])))


def test_board_applies_the_gyro_matrix(tmp_path, built):
    """Ideal chips: with the identity the board turns 90 deg; with a z row of 1.1 (and a
    cross-axis term from x, which a turn about z does not excite) it turns 99 deg."""
    base = _yaw_turn(tmp_path, sp.default_calib())
    G = [1.0, 0, 0, 0, 1.0, 0, 0.05, 0, 1.1]
    scaled = _yaw_turn(tmp_path, dict(sp.default_calib(), gyr_matrix=G))
    assert base == pytest.approx(90.0, abs=0.5)
    assert scaled / base == pytest.approx(1.1, abs=0.005)
