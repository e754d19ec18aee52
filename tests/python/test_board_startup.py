"""The simulated board across power-ons and at rest: a calibration saved in its EEPROM
(hil_sim --eeprom) is what the next power-on uses, the start-up gyro offsets are the
mean of four still windows, and the rest refresh fires on chips with datasheet noise."""
import subprocess

import numpy as np
from scipy.spatial.transform import Rotation

from strapdown.board import session as C
from strapdown.board import compare as board_cmp
from strapdown.board import firmware as board_fw
from strapdown.io import serial_protocol as sp

LSB = sp.DEFAULT_SCALE["gyr_lsb"]
GYR_OFF = np.radians([-2.9, 6.7, -1.3])


def still_traj(path, seconds, gyr=None):
    """At rest at a tilted attitude; gyr(t) (N, 3) added to what the gyro reads."""
    from strapdown import io
    from strapdown.recording import Recording, write_csv
    t = np.arange(0.0, seconds, 1 / 200.0)
    C.traj_csv(path, t, Rotation.from_euler("ZYX", np.tile([0.4, -0.15, 0.3], (len(t), 1))))
    if gyr is not None:
        rec = io.load(path)
        write_csv(Recording(rec.t, rec.gyr + gyr(rec.t), rec.acc, rec.mag, rec.q_ref), path)
    return path


def sim(tmp_path, traj, uart_in, *extra, mode="ekf"):
    d = board_fw.fw_dir(mode)
    (tmp_path / "in.bin").write_bytes(uart_in)
    out = tmp_path / "out.bin"
    r = subprocess.run([str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj",
                        str(traj), "--uart-in", str(tmp_path / "in.bin"), "--uart-out", str(out),
                        "--quiet", *extra], capture_output=True, text=True)
    return r, (out.read_bytes() if r.returncode == 0 else b"")


def cfg(mode="ekf"):
    return sp.config_frame({"mode": mode, "rate_hz": 50, "mag_ref": C.SIM_MAG_REF})


def test_eeprom_image_carries_the_calibration_to_the_next_power_on(tmp_path, built):
    traj = still_traj(tmp_path / "t.csv", 2.0)
    ee = tmp_path / "ee.bin"
    cal = dict(sp.default_calib(), acc_offset=[0.2, -0.4, 1.2],
               mag_matrix=[0.98, 0.17, 0, -0.17, 0.98, 0, 0, 0, 1.02])
    r, _ = sim(tmp_path, traj, sp.calib_frame(cal, save=True) + cfg(), "--eeprom", str(ee))
    assert r.returncode == 0 and ee.stat().st_size == 1024
    # the next power-on: only a CONFIG; the board loads the record it stored
    r, data = sim(tmp_path, traj, cfg(), "--eeprom", str(ee))
    _, _, conv = board_cmp.decode(data)
    assert conv.calib["source"] == "eeprom" and conv.calib["hash"] == sp.calib_hash(cal)
    # without the image the same board starts on its defaults (a new EEPROM: erased)
    r, data = sim(tmp_path, traj, cfg(), "--eeprom", str(tmp_path / "new.bin"))
    assert board_cmp.decode(data)[2].calib["source"] == "default"
    # an image of the wrong size: one line, non-zero exit, nothing run
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\xff" * 100)
    r, _ = sim(tmp_path, traj, cfg(), "--eeprom", str(bad))
    assert r.returncode == 2 and "not a 1024-byte EEPROM image" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_startup_offsets_are_the_mean_of_four_still_windows(tmp_path, built):
    """ekf_rw (no rest refresh): the gyro reads 0.4 deg/s more on x during the first
    window (16 samples, to 0.39 s) only: the start-up offset carries a quarter of it
    (the mean of 64 samples). Offsets from the first window alone (the window count
    set to one) leave all of it and fail here: tried."""
    extra = np.radians([0.4, 0.0, 0.0])
    traj = still_traj(tmp_path / "t.csv", 3.0,
                      lambda t: GYR_OFF + np.where(t[:, None] < 0.397, extra, 0.0))
    r, data = sim(tmp_path, traj, cfg("ekf_rw"), "--imu", "ideal", mode="ekf_rw")
    rows, _, _ = board_cmp.decode(data)
    assert rows[16]["gyr_cal"] == "startup" and rows[-1]["gyr_cal"] == "startup"
    first = np.array(rows[20]["gyr_off16"]) / 16 * LSB   # after the first window
    final = np.array(rows[-1]["gyr_off16"]) / 16 * LSB   # after four
    assert np.allclose(first, GYR_OFF + extra, atol=LSB / 2)
    assert np.allclose(final, GYR_OFF + extra / 4, atol=LSB / 2)


def test_rest_refresh_fires_on_datasheet_noise(tmp_path, built):
    """At rest on the `published` chips (datasheet noise, on top of the paper's noise in
    the trajectory), ekf refreshes its offsets within a few windows, and they come within
    0.15 deg/s of the chip's zero-rate output. With range limits below that noise (29
    gyro / 8 accelerometer counts) no window is ever still enough and this fails: tried."""
    from strapdown.cli.main import main
    traj = tmp_path / "t.csv"
    assert main(["simulate", "--profile", "static", "--rate", "200", "--duration", "8",
                 "--seed", "5", "--attitude", "-15", "10", "60", "-o", str(traj)]) == 0
    r, data = sim(tmp_path, traj, cfg(), "--imu", "published", "--seed", "4")
    rows, _, _ = board_cmp.decode(data)
    cal = [x["gyr_cal"] for x in rows]
    assert cal.count("rest") > len(rows) / 3
    off = np.array(rows[-1]["gyr_off16"]) / 16 * LSB
    assert np.all(np.abs(off - GYR_OFF) < np.radians(0.15)), np.degrees(off - GYR_OFF)
