"""The simulated SEN-10724 against the board's documentation: each chip's mounting
(sim/hil/sen10724_board.h, from Razor AHRS's and FreeIMU's SEN-10724 mappings) inverted
by the harness and applied by the firmware (sen10724.cpp) must give back the truth in
the body frame; the imperfection presets put the published offsets where a real board
has them; bus faults (a chip that stops answering, a slave holding SDA) are survived.

Mutants tried once each (all failed these tests, as they must):
- firmware mapping swapped: the magnetometer fed straight as (X, Y, Z) into the body
  frame (the old driver) -> test_static_board_reads_the_body_frame_truth fails (mag);
  the accelerometer as (X, Y, Z) -> the same test fails (acc);
- harness table swapped: MOUNT_MAG = identity -> the same test fails (mag);
  MOUNT_GYR = identity -> test_gyro_axes_follow_the_body_rates fails;
- twi_recover() not called in sen10724_begin/read -> test_stuck_bus_at_power_on_is_cleared
  fails (the bus never clears, no sample);
- MOUNT_MAG a reflection, diag(1, 1, -1) -> test_board_table_holds_proper_rotations fails."""
import subprocess

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strapdown.board import compare as board_cmp
from strapdown.board import firmware as board_fw
from strapdown.cli.main import main
from strapdown.io import serial_protocol as sp

from test_hil import MAG_REF, G, read_csv, trajectory

LSB = sp.DEFAULT_SCALE


def constant_rate(path, w, seconds=2.0, rate=400.0):
    """Canonical CSV of a constant body rate w (rad/s) from a generic attitude."""
    t = np.arange(0.0, seconds, 1.0 / rate)
    R = Rotation.from_euler("ZYX", [0.4, -0.3, 0.25]) * Rotation.from_rotvec(np.outer(t, w))
    acc = R.inv().apply([0.0, 0.0, -G])
    mag = R.inv().apply(MAG_REF)
    xyzw = R.as_quat()
    cols = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,q_w,q_x,q_y,q_z"
    np.savetxt(path, np.column_stack([t, np.tile(w, (len(t), 1)), acc, mag, xyzw[:, 3],
                                      xyzw[:, :3]]),
               delimiter=",", header=cols, comments="", fmt="%.10g")


def run_raw(tmp_path, traj, *extra):
    out = tmp_path / "raw.csv"
    assert main(["hil", str(traj), "-o", str(out), "--mode", "raw", "--mag-ref",
                 *map(str, MAG_REF), "--no-build", *extra]) == 0
    head, a = read_csv(out)
    # the board subtracts the gyro offsets it measures at rest: the chip's own reading
    # is gyr_raw_*
    a[:, 1:4] = a[:, [head.index(f"gyr_raw_{c}") for c in "xyz"]]
    return head, a


def test_static_board_reads_the_body_frame_truth(tmp_path, built):
    """A generic attitude (every axis of gravity and field distinct and non-zero):
    what the board sends equals the truth in the body frame to half a count, on
    every axis, so any permutation or sign error in either mounting shows."""
    traj = tmp_path / "static.csv"
    _, _, acc, mag, _ = trajectory(traj, seconds=1.5, moving=False)
    assert np.all(np.abs(acc[0]) > 0.5) and np.all(np.abs(mag[0]) > 1.0)
    assert len(set(np.round(np.abs(acc[0]), 2))) == 3 and len(set(np.round(np.abs(mag[0]), 2))) == 3
    head, a = run_raw(tmp_path, traj, "--imu", "ideal")
    assert len(a) > 30
    assert np.all(np.abs(a[:, 4:7] - acc[0]) <= 0.5 * LSB["acc_lsb"] + 1e-6)
    assert np.all(np.abs(a[:, 7:10] - mag[0]) <= 0.5 * LSB["mag_lsb"] + 1e-6)


def test_gyro_axes_follow_the_body_rates(tmp_path, built):
    w = np.array([0.3, -0.5, 0.8])
    traj = tmp_path / "spin.csv"
    constant_rate(traj, w)
    head, a = run_raw(tmp_path, traj, "--imu", "ideal")
    assert np.all(np.abs(a[:, 1:4] - w) <= 0.5 * LSB["gyr_lsb"] + 1e-6)


def test_published_offsets_show_in_the_body_frame(tmp_path, built):
    """The default preset: the issue's board, gyro -2.9 / 6.7 / -1.3 deg/s and
    accelerometer -25 / +42 / -125 mg, in the body frame (through the chips' own
    axes and back), plus datasheet-typical noise; ideal chips are exact."""
    traj = tmp_path / "static.csv"
    _, _, acc, mag, _ = trajectory(traj, seconds=3.0, moving=False)
    _, a = run_raw(tmp_path, traj)
    gyr_off = np.degrees(a[:, 1:4].mean(0))
    assert np.allclose(gyr_off, [-2.9, 6.7, -1.3], atol=0.03 * 6.7 + 0.1)
    acc_off_mg = (a[:, 4:7].mean(0) - acc[0]) / G * 1e3
    assert np.allclose(acc_off_mg, [-25, 42, -125], atol=20)
    assert 0.2 < np.degrees(a[:, 1:4].std(0)).mean() < 0.6  # 0.38 deg/s rms noise
    _, b = run_raw(tmp_path, traj, "--imu", "published", "--seed", "7")
    assert not np.allclose(a[:, 4:7].mean(0), b[:, 4:7].mean(0), atol=1e-4)  # another draw
    _, c = run_raw(tmp_path, traj, "--imu", "ideal")
    assert np.all(c[:, 1:7].std(0) < 1e-9)  # no noise: every sample the same count


def test_datasheet_preset_stays_within_the_limits(tmp_path, built):
    traj = tmp_path / "static.csv"
    _, _, acc, _, _ = trajectory(traj, seconds=1.5, moving=False)
    offs = []
    for seed in (1, 2, 3):
        _, a = run_raw(tmp_path, traj, "--imu", "datasheet", "--seed", str(seed))
        g = np.degrees(a[:, 1:4].mean(0))
        assert np.all(np.abs(g) <= 40 * 1.06 + 1)  # ZRO +-40 deg/s, scale +-6 %
        offs.append(g)
    assert np.std(offs) > 5  # really drawn, not one fixed board


def harness(tmp_path, traj, *extra, mode="ekf", seconds=None):
    d = board_fw.fw_dir(mode)
    cfg = tmp_path / "cfg.bin"
    cfg.write_bytes(sp.config_frame({"mode": mode, "rate_hz": 50, "mag_ref": MAG_REF.tolist()}))
    dump = tmp_path / "uart.bin"
    cmd = [str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj", str(traj),
           "--uart-in", str(cfg), "--uart-out", str(dump), *extra]
    if seconds:
        cmd += ["--duration", str(seconds)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=True)
    rows, dec, conv = board_cmp.decode(dump.read_bytes())
    return rows, dec, conv, r.stderr


def test_gyro_that_stops_answering_is_flagged_and_the_loop_keeps_its_rate(tmp_path, built):
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=3.0)
    rows, dec, conv, log = harness(tmp_path, traj, "--nack", "gyr", "1.0", "2.0")
    t = np.array([r["t"] for r in rows])
    st = np.array([r["status"] for r in rows])
    gyr = np.array([r["gyr"] for r in rows])
    gone = (st & sp.ST_GYR_ERR) != 0
    assert gone.any() and not gone[t < 0.9].any() and not gone[t > 2.1].any()
    assert np.all(np.isnan(gyr[gone])) and np.all(np.isfinite(gyr[~gone]))
    assert 45 <= gone.sum() <= 52  # ~1 s at 50 Hz: every sample of the window
    assert np.all(np.abs(np.diff(t) - 0.02) < 2e-4) and rows[-1]["missed"] == 0
    assert conv.hello["chips"] == 7  # it answered at start-up


def test_stuck_bus_at_power_on_is_cleared(tmp_path, built):
    """A slave left mid-read (a DTR reset) holds SDA low: no chip answers until the
    master clocks it out (twi_recover at start-up); the board streams within 1 s."""
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=2.0)
    rows, dec, conv, log = harness(tmp_path, traj, "--stuck-bus", "9")
    assert "stuck bus cleared" in log, log
    cleared = float(log.split("stuck bus cleared at ")[1].split()[0])
    assert cleared < 0.1
    assert conv.hello["chips"] == 7  # every identity check passed after the recovery
    t = np.array([r["t"] for r in rows])
    st = np.array([r["status"] for r in rows])
    first_good = t[(st & (sp.ST_ACC_ERR | sp.ST_GYR_ERR | sp.ST_MAG_ERR)) == 0][0]
    assert first_good < 1.0
    assert len(rows) > 80


def test_reset_in_the_middle_of_a_read_leaves_the_bus_stuck_and_it_recovers(tmp_path, built):
    """A reset while a burst is being read (--reset-in-read): the chip keeps SDA low
    across the MCU reset; the restarted firmware clears it and finds every chip."""
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=3.0)
    rows, dec, conv, log = harness(tmp_path, traj, "--reset-in-read", "1.0")
    assert "holds SDA low" in log and "stuck bus cleared" in log, log
    reset = float(log.split("reset at ")[1].split()[0])
    cleared = float(log.split("stuck bus cleared at ")[1].split()[0])
    assert 0 < cleared - reset < 0.1
    assert dec.resets == 1
    assert conv.hello["chips"] == 7  # the restarted firmware found all three chips


def test_bus_takes_its_real_time_at_400khz(tmp_path, built):
    """simavr's TWI finishes a byte in a few cycles; the harness holds the CPU for each
    step's bits at the programmed rate (TWBR = 12: 400 kHz, 2.5 us a bit), so the loop's
    CPU time includes the real bus time: three 6-byte burst reads a sample = 252 bits =
    0.63 ms at 50 Hz = 3.15 % of the period more than with simavr's own timing."""
    import re
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=3.0)
    _, _, _, log_real = harness(tmp_path, traj, "--bus-timing", "real")
    _, _, _, log_sim = harness(tmp_path, traj, "--bus-timing", "simavr")
    bits = int(re.search(r"(\d+) bit times", log_real).group(1))
    held = float(re.search(r"CPU held ([\d.]+) ms", log_real).group(1))
    assert held == pytest.approx(bits * 2.5e-3, rel=0.01)
    awake = [float(re.search(r"CPU awake ([\d.]+) %", g).group(1)) for g in (log_real, log_sim)]
    assert awake[0] - awake[1] == pytest.approx(252 * 2.5e-6 / 0.02 * 100, abs=0.3)


def test_chip_registers_follow_the_datasheets(built):
    """The virtual chips at bus level (hil_sim --chip-test, no firmware), body-frame
    input gyro (0.3, -0.5, 0.8) rad/s, acc (1, 2, -9) m/s^2, field (20, -5, 40) uT."""
    import json
    out = subprocess.run([str(board_fw.fw_dir("ekf") / "hil_sim"), "--chip-test"], check=True,
                         capture_output=True, text=True).stdout
    r = json.loads(out)
    # ITG-3200: WHO_AM_I 0x68; TEMP_OUT = -13200 + 280 (T - 35) at 25 degC
    assert r["itg_who_am_i"] == 0x68
    assert r["itg_temp_out"] == -13200 + 280 * (25 - 35)
    # chip axes = (-y, -x, -z) of the body (Razor), 14.375 LSB/(deg/s) at FS_SEL = 3
    chip = np.degrees([0.5, -0.3, -0.8]) * 14.375
    assert np.allclose(r["itg_fs3"], chip, atol=0.5)
    assert r["itg_fs0"] == [0, 0, 0]  # FS_SEL = 0 is reserved: no usable output
    assert r["itg_sleep_frozen"] == 1 and r["itg_awake_changed"] == 1
    assert r["itg_reset_dlpf_fs"] == 0  # H_RESET: registers back to their defaults
    # HMC5883L: nothing before 2 / f_DO after the mode write, then RDY; X, Z, Y order;
    # chip axes = (x, -y, -z) of the body; 1090 LSB/G = 10.9 LSB/uT
    assert r["hmc_early"] == [0, 0, 0] and r["hmc_early_rdy"] == 0
    assert r["hmc_ready_rdy"] == 1 and r["hmc_rdy_after_read"] == 0
    assert np.allclose(r["hmc_xzy"], np.array([20, -40, 5]) * 10.9, atol=0.5)
    # plain increment through the map: CRA CRB MODE, data X Z Y, status, 'H' '4' '3',
    # then invalid addresses read 0
    f = r["hmc_from_0"]
    assert f[:3] == [0x18, 0x20, 0x00] and f[10:13] == [ord("H"), ord("4"), ord("3")]
    assert f[13:] == [0, 0, 0]
    assert (f[3] << 8 | f[4]) == r["hmc_xzy"][0]
    # ADXL345: DEVID 0xE5, zeros in standby, chip axes = (-y, -x, -z) of the body
    assert r["adxl_devid"] == 0xE5 and r["adxl_standby"] == [0, 0, 0]
    assert np.allclose(r["adxl_xyz"], np.array([-2.0, -1.0, 9.0]) / (0.0039 * G), atol=0.5)
    assert r["gyr_nack_inside"] == 1 and r["gyr_ack_after"] == 1 and r["stuck_acc_nack"] == 1


def test_board_table_holds_proper_rotations():
    """Each mounting in sim/hil/sen10724_board.h is a rotation (orthonormal, det +1):
    a reflection there would be a mirrored board no firmware mapping could match."""
    import re
    text = (board_fw.REPO / "sim/hil/sen10724_board.h").read_text()
    for name in ("ACC", "GYR", "MAG"):
        m = re.search(r"MOUNT_%s\[3\]\[3\] = \{(.*?)\};" % name, text)
        M = np.array([int(v) for v in re.findall(r"-?\d+", m.group(1))], float).reshape(3, 3)
        assert np.allclose(M @ M.T, np.eye(3)) and np.linalg.det(M) == pytest.approx(1.0)


@pytest.mark.parametrize("opts,msg", [
    (["--nack", "gyr", "5", "2"], "--nack gyr: needs 0 <= T0 < T1"),
    (["--nack", "baro", "1", "2"], "--nack: unknown chip"),
    (["--nack", "gyr", "x", "2"], "must be numbers"),
    (["--stuck-bus", "0"], "--stuck-bus takes 1..9 clocks"),
    (["--board-mag-hard", "1", "nan", "0"], "values must be finite"),
])
def test_bad_fault_options_are_one_line_errors(tmp_path, built, capsys, opts, msg):
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=1.0)
    rc = main(["hil", str(traj), "-o", str(tmp_path / "o.csv"), "--mag-ref", *map(str, MAG_REF),
               "--no-build", *opts])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
