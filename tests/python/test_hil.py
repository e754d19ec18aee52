"""The real firmware on a simulated Uno (simavr, virtual SEN-10724): the
configuration reaches the board, the sensors it reads match the trajectory (body
frame) to the chips' resolution, its estimate tracks the truth and agrees with a
float64 host run of the same C core. Builds the firmware and the harness itself (via
strapdown hil). The virtual chips are imperfect (the harness's default `published`
preset: offsets, scale and cross-axis errors, noise) unless a test needs exactness
(`--imu ideal`)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strapdown.cli import hil
from strapdown.cli.main import main
from strapdown import io as strapdown_io
from strapdown.io import serial_protocol as sp

MAG_REF = np.array([17.0, -6.5, -13.9])  # uT, N E D
G = 9.80665


def trajectory(path, seconds=4.0, rate=400.0, moving=True):
    """Canonical CSV (NED, SI) of a smooth rotation, with truth q_w..q_z; no noise."""
    t = np.arange(0.0, seconds, 1.0 / rate)
    if moving:
        w = np.column_stack([0.6 * np.sin(1.3 * t), 0.5 * np.sin(0.7 * t + 1.0),
                             0.8 * np.cos(0.9 * t)])
    else:
        w = np.zeros((len(t), 3))
    rots = [Rotation.from_euler("ZYX", [0.3, 0.2, -0.1])]
    for k in range(1, len(t)):
        rots.append(rots[-1] * Rotation.from_rotvec(0.5 * (w[k - 1] + w[k]) / rate))
    R = Rotation.concatenate(rots)  # body -> NED
    acc = R.inv().apply([0.0, 0.0, -G])
    mag = R.inv().apply(MAG_REF)
    xyzw = R.as_quat()
    q = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    cols = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,q_w,q_x,q_y,q_z"
    np.savetxt(path, np.column_stack([t, w, acc, mag, q]), delimiter=",", header=cols,
               comments="", fmt="%.10g")
    return t, w, acc, mag, q


def board_uart(tmp_path, mode, seconds, *extra):
    """The board's UART bytes for `seconds` of a fresh trajectory in `mode` (also left in
    tmp_path / "uart.bin"), on the default imperfect chips."""
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=seconds)
    dump = tmp_path / "uart.bin"
    assert main(["hil", str(traj), "-o", str(tmp_path / "h.csv"), "--mode", mode, "--mag-ref",
                 *map(str, MAG_REF), "--uart-dump", str(dump), "--no-build", *extra]) == 0
    return dump.read_bytes()


def read_csv(path):
    import csv
    with open(path) as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith('#')]  # header lines
    head = rows[0]
    return head, np.array(rows[1:], float)


@pytest.mark.parametrize("mode", ["mekf", "ekf", "ekf_rw"])
def test_board_tracks_truth_and_agrees_with_host(tmp_path, built, mode, capsys):
    traj = tmp_path / "traj.csv"
    _, _, _, _, _ = trajectory(traj)
    # imperfect chips: the board and the host run the same filter on the same samples
    out_p, dump_p = tmp_path / "hil_p.csv", tmp_path / "uart_p.bin"
    assert main(["hil", str(traj), "-o", str(out_p), "--mode", mode, "--mag-ref",
                 *map(str, MAG_REF), "--uart-dump", str(dump_p), "--no-build"]) == 0
    rows_p, _, conv_p = hil.decode(dump_p.read_bytes())
    # the board's mekf runs with its own defaults, the EKFs with the configuration's
    host = (lambda conv: {}) if mode == "mekf" else (lambda conv: hil.host_params(conv.config))
    res_p = hil.compare(rows_p, mode, "ned", MAG_REF, "balanced", host(conv_p))
    assert res_p["max_deg"] < 0.1
    # exact chips: the whole chain (mounting, scales, filter) tracks the truth
    out, dump = tmp_path / "hil.csv", tmp_path / "uart.bin"
    rc = main(["hil", str(traj), "-o", str(out), "--mode", mode, "--mag-ref", *map(str, MAG_REF),
               "--uart-dump", str(dump), "--no-build", "--imu", "ideal"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "float32 vs host float64" in text
    head, a = read_csv(out)
    assert head[:10] == ["t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z",
                         "mag_x", "mag_y", "mag_z"]
    qcols = [head.index(f"{mode}_q_{c}") for c in "wxyz"]
    assert len(a) > 150  # 50 Hz for ~3.9 s after start-up
    dt = np.diff(a[:, 0])
    assert np.all(np.abs(dt - 0.02) < 2e-4)  # timer-paced, microsecond stamps
    assert a[-1, head.index("missed")] == 0

    rows, dec, conv = hil.decode(dump.read_bytes())
    assert conv.config["source"] == "frame" and conv.config["mode"] == mode
    assert np.allclose(conv.config["mag_ref"], MAG_REF, rtol=1e-6)  # reached the board
    assert dec.stats()["corrupted"] == 0 and dec.stats()["dropped"] == 0
    res = hil.compare(rows, mode, "ned", MAG_REF, "balanced", host(conv), rec=None)
    assert res["n"] == len(rows)
    assert res["max_deg"] < 0.1  # the issue's agreement target, at every sample

    # truth at the board's sample times
    from strapdown import io
    rec = io.load(traj)
    qt = hil.truth_at(rec, a[:, 0])
    err = hil.quat_angle_deg(a[:, qcols], qt)
    late = a[:, 0] > 1.0
    assert np.sqrt(np.mean(err[late] ** 2)) < 1.5
    assert err[late].max() < 3.0


def test_raw_mode_reads_the_chips_right(tmp_path, built, capsys):
    """Static board: what the firmware read equals the trajectory within each chip's LSB
    (checks axis order, the HMC5883L's X, Z, Y big-endian layout and the scale factors)."""
    traj = tmp_path / "static.csv"
    _, _, acc, mag, _ = trajectory(traj, seconds=2.0, moving=False)
    out, dump = tmp_path / "raw.csv", tmp_path / "uart.bin"
    rc = main(["hil", str(traj), "-o", str(out), "--mode", "raw", "--mag-ref", *map(str, MAG_REF),
               "--uart-dump", str(dump), "--no-build", "--imu", "ideal"])
    assert rc == 0
    head, a = read_csv(out)
    assert not any(c.endswith("_q_w") for c in head)
    assert len(a) > 40
    lsb = sp.DEFAULT_SCALE
    assert np.all(np.abs(a[:, 4:7] - acc[0]) <= 0.5 * lsb["acc_lsb"] + 1e-6)
    assert np.all(np.abs(a[:, 7:10] - mag[0]) <= 0.5 * lsb["mag_lsb"] + 1e-6)
    assert np.all(np.abs(a[:, 1:4]) <= 0.5 * lsb["gyr_lsb"])

    # the recorder decodes the same capture to the same rows (estimate/allan input)
    rec_csv = tmp_path / "rec.csv"
    assert main(["record", "--input", str(dump), "-o", str(rec_csv), "--quiet"]) == 0
    head2, b = read_csv(rec_csv)
    assert head2 == head
    assert np.allclose(b[:, 1:10], a[:, 1:10]) and np.allclose(b[:, 0] + 0.0, a[:, 0])
    from strapdown import io
    r = io.load(rec_csv)
    assert len(r) == len(b) and np.all(np.isfinite(r.acc))


def test_recorder_survives_corrupted_capture(tmp_path, built, capsys):
    data = bytearray(board_uart(tmp_path, "ekf", 2.5))
    rng = np.random.default_rng(1)
    for i in rng.choice(np.arange(200, len(data)), 15, replace=False):
        data[i] ^= 0x5A
    bad = tmp_path / "bad.bin"
    bad.write_bytes(bytes(data[:-17]))  # killed mid-frame too
    out = tmp_path / "rec.csv"
    assert main(["record", "--input", str(bad), "-o", str(out), "--quiet"]) == 0
    msg = capsys.readouterr().out
    assert "corrupted" in msg
    head, a = read_csv(out)
    n_good = len(hil.decode((tmp_path / "uart.bin").read_bytes())[0])
    assert n_good - 16 <= len(a) < n_good
    assert np.all(np.diff(a[:, 0]) > 0)
    assert main(["record", "--input", str(tmp_path / "missing.bin"), "-o", str(out)]) == 2


def test_record_from_a_serial_port(tmp_path, built, capsys):
    """`strapdown record --port` on a pseudo-terminal fed with a board capture: rows
    arrive and are flushed while the port is open, --duration stops it."""
    import os
    import threading
    import time

    data = board_uart(tmp_path, "ekf_rw", 3.0)
    master, slave = os.openpty()
    import tty
    tty.setraw(slave)
    out = tmp_path / "port.csv"
    seen_rows = [0]  # most rows seen on disk while the recorder was still running
    done = threading.Event()

    def board():
        for k in range(0, len(data), 100):  # about the board's own pace
            os.write(master, data[k:k + 100])
            time.sleep(0.02)
            if not done.is_set() and out.exists():
                with open(out) as fh:
                    seen_rows[0] = max(seen_rows[0], sum(1 for _ in fh) - 1)

    th = threading.Thread(target=board, daemon=True)
    th.start()
    rc = main(["record", "--port", os.ttyname(slave), "-o", str(out), "--duration", "1.5", "--quiet"])
    done.set()
    th.join(10)
    os.close(master)
    os.close(slave)
    assert rc == 0
    head, a = read_csv(out)
    assert "ekf_rw_q_w" in head
    assert 70 <= len(a) <= 76  # 1.5 s at 50 Hz
    assert seen_rows[0] > 0  # rows were on disk before the recorder stopped


def run_image(tmp_path, mode_image, seconds, config=None):
    """hil_sim on the image that holds `mode_image` (hil.fw_dir), optionally with one
    CONFIG frame from the PC; the decoded frames of its UART."""
    import subprocess
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=seconds)
    d = hil.fw_dir(mode_image)
    cmd = [str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj", str(traj),
           "--uart-out", str(tmp_path / "uart.bin"), "--quiet"]
    if config is not None:
        (tmp_path / "cfg.bin").write_bytes(sp.config_frame(config))
        cmd += ["--uart-in", str(tmp_path / "cfg.bin")]
    subprocess.run(cmd, check=True)
    data = (tmp_path / "uart.bin").read_bytes()
    return sp.Decoder().feed(data), data


def test_default_image_runs_mekf_without_a_configuration(tmp_path, built):
    """The default image (make firmware) holds mekf and starts in it when the PC sends
    nothing: HELLO lists raw + mekf, CONFIG_ACK says 'default' with mode mekf, and the
    estimates are mekf's, finite once started. (Run on the paper's image, whose first
    mode is ekf, it fails at the HELLO.)"""
    frames, _ = run_image(tmp_path, "mekf", 3.0)
    hello = [f.fields for f in frames if f.type == sp.HELLO]
    assert len(hello) == 1 and hello[0]["modes"] == (1 << sp.MODES["raw"]) | (1 << sp.MODES["mekf"])
    ack = [f.fields for f in frames if f.type == sp.CONFIG_ACK]
    assert len(ack) == 1 and ack[0]["source"] == "default" and ack[0]["mode"] == "mekf"
    est = [f.fields for f in frames if f.type == sp.EST]
    assert len(est) > 60 and all(e["mode"] == "mekf" for e in est)
    assert np.all(np.isfinite([e["q"] for e in est[5:]]))


def test_paper_image_runs_both_ekfs_by_configuration(tmp_path, built):
    """The paper's image (FW_VARIANT=paper) holds ekf (its default mode) and ekf_rw; a
    CONFIG selects ekf_rw."""
    frames, _ = run_image(tmp_path, "ekf", 2.5, {"mode": "ekf_rw", "mag_ref": MAG_REF.tolist()})
    hello = [f.fields for f in frames if f.type == sp.HELLO][0]
    assert hello["modes"] == sum(1 << sp.MODES[m] for m in ("raw", "ekf", "ekf_rw"))
    ack = [f.fields for f in frames if f.type == sp.CONFIG_ACK][0]
    assert ack["source"] == "frame" and ack["result"] == "ok" and ack["mode"] == "ekf_rw"
    est = [f.fields for f in frames if f.type == sp.EST]
    assert len(est) > 50 and all(e["mode"] == "ekf_rw" for e in est)


def test_mode_absent_from_the_image_is_refused_in_one_line(tmp_path, built, capsys):
    """A CONFIG for a mode the image does not hold (ekf on the default image): the board
    says so in CONFIG_ACK and streams raw counts; the recorder says it in one line."""
    frames, data = run_image(tmp_path, "mekf", 2.0, {"mode": "ekf", "mag_ref": MAG_REF.tolist()})
    ack = [f.fields for f in frames if f.type == sp.CONFIG_ACK][0]
    assert ack["result"] == "mode not in this image" and ack["mode"] == "raw"
    assert not any(f.type == sp.EST for f in frames)
    assert sum(f.type == sp.RAW for f in frames) > 50
    out = tmp_path / "rec.csv"
    assert main(["record", "--input", str(tmp_path / "uart.bin"), "-o", str(out), "--quiet"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "refused" in ln]
    assert err == ["strapdown record: warning: the board refused the configuration sent "
                   "(mode not in this image)"]
    head, _ = read_csv(out)
    assert not any(c.endswith("_q_w") for c in head)


def test_image_that_does_not_fit_is_refused_in_one_line(tmp_path, built, capsys, monkeypatch):
    """An image past the room beside the bootloader (here the real default image against a
    room made 2,000 B smaller through make's FW_FLASH_MAX): `hil` says so in one line,
    with the excess, and points to the host; nothing is written. (With hil not reading
    make's message, the error is a generic build failure: tried, it fails here.)"""
    import subprocess
    size = subprocess.run(["avr-size", str(hil.fw_dir("mekf") / "strapdown_imu.elf")],
                          capture_output=True, text=True, check=True).stdout.splitlines()[1]
    text, data = (int(v) for v in size.split()[:2])
    monkeypatch.setenv("FW_FLASH_MAX", str(text + data - 2000))
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=1.0)
    rc = main(["hil", str(traj), "-o", str(tmp_path / "m.csv"), "--mode", "mekf",
               "--mag-ref", *map(str, MAG_REF), "--imu", "ideal"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "default firmware image does not fit the ATmega328P's flash (2000 B over" in err
    assert not (tmp_path / "m.csv").exists()


def test_missing_magnetometer_never_hangs(tmp_path, built, capsys):
    """A chip that never acknowledges: the identity check reports it, the loop keeps its
    rate (bus error, no hang), the samples are flagged, NaN, and the filter gives the tilt
    from gravity with the heading from the gyro (flag NO_MAG), never NaN."""
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=2.0)
    out = tmp_path / "nomag.csv"
    rc = main(["hil", str(traj), "-o", str(out), "--mode", "ekf", "--mag-ref", *map(str, MAG_REF),
               "--absent", "mag", "--no-build"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "identity check failed: HMC5883L" in text and "no on-board estimate" not in text
    head, a = read_csv(out)
    assert len(a) > 90 and a[-1, head.index("missed")] == 0
    assert np.all(np.isnan(a[:, 7:10])) and np.all(np.isfinite(a[:, 1:7]))
    assert np.all(a[:, head.index("status")].astype(int) & sp.ST_MAG_ERR)
    flags = a[:, head.index("flags")].astype(int)
    assert np.all(flags & 0x20) and not np.any(flags & 0x02)  # tilt-only, initialised
    q = a[:, [head.index(f"ekf_q_{c}") for c in "wxyz"]]
    assert q.shape[1] == 4 and np.all(np.isfinite(q))


def test_config_saved_in_eeprom_survives_a_reset(tmp_path, built):
    """CONFIG with save=1, then a reset without the PC sending it again: the board takes
    the EEPROM copy (CONFIG_ACK source 'eeprom'); the recorder's time axis stays increasing."""
    import subprocess
    traj = tmp_path / "traj.csv"
    trajectory(traj, seconds=3.5)
    cfg = tmp_path / "cfg.bin"
    cfg.write_bytes(sp.config_frame({"mode": "ekf_rw", "rate_hz": 40, "save": 1,
                                     "mag_ref": MAG_REF.tolist(), "mag_offset": [1.5, -2.0, 0.25]}))
    dump = tmp_path / "uart.bin"
    d = hil.fw_dir("ekf_rw")
    subprocess.run([str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj",
                    str(traj), "--uart-in", str(cfg), "--uart-out", str(dump), "--reset-at", "1.0",
                    "--quiet"], check=True)
    dec = sp.Decoder()
    frames = dec.feed(dump.read_bytes())
    acks = [f.fields for f in frames if f.type == sp.CONFIG_ACK]
    assert [a["source"] for a in acks] == ["frame", "eeprom"]
    assert acks[1]["mode"] == "ekf_rw" and acks[1]["rate_hz"] == 40
    cal_acks = [f.fields for f in frames if f.type == sp.CALIB_ACK]  # calibration: its own frame
    assert cal_acks[-1]["source"] == "eeprom"
    assert np.allclose(cal_acks[-1]["mag_offset"], [1.5, -2.0, 0.25])
    assert dec.resets == 1 and dec.dropped == 0
    rows, _, _ = hil.decode(dump.read_bytes())
    t = np.array([r["t"] for r in rows])
    assert np.all(np.diff(t) > 0)
    assert np.all(np.abs(np.diff(t)[:10] - 0.025) < 2e-4)  # 40 Hz from the stored config


def test_record_sends_the_configuration_after_hello(tmp_path, built):
    """A real board resets when the port opens: the recorder waits for its HELLO, then
    sends the CONFIG frame of --config (the reference field and calibration reach the
    board without rebuilding)."""
    import json
    import os
    import select
    import threading
    import time
    import tty

    data = board_uart(tmp_path, "ekf", 2.5)
    hello_len = sp.OVERHEAD + sp.PAYLOAD_LEN[sp.HELLO]
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"mode": "ekf_rw", "rate_hz": 40, "mag_ref": [20.0, 1.0, 40.0],
                               "mag_offset": [3.0, 0.0, -1.0]}))
    master, slave = os.openpty()
    tty.setraw(slave)
    got = {}

    def board():
        time.sleep(0.5)  # the port is open (pyserial flushes input on open), the board boots
        os.write(master, data[:hello_len])
        buf = b""
        while select.select([master], [], [], 5.0)[0]:
            buf += os.read(master, 256)
            frames = sp.Decoder().feed(buf)
            if any(f.type == sp.CONFIG for f in frames):
                got["frames"] = frames
                break
        for k in range(hello_len, len(data), 200):
            os.write(master, data[k:k + 200])

    th = threading.Thread(target=board, daemon=True)
    th.start()
    out = tmp_path / "port.csv"
    rc = main(["record", "--port", os.ttyname(slave), "-o", str(out), "--duration", "1.0",
               "--config", str(cfg), "--quiet"])
    th.join(10)
    os.close(master)
    os.close(slave)
    assert rc == 0
    cal, f = got["frames"][:2]  # the calibration goes in a CALIB frame before the CONFIG
    assert cal.type == sp.CALIB and f.type == sp.CONFIG
    assert f.fields["mode"] == "ekf_rw" and f.fields["rate_hz"] == 40
    assert f.fields["mag_ref"] == [20.0, 1.0, 40.0] and cal.fields["mag_offset"] == [3.0, 0.0, -1.0]
    head, a = read_csv(out)
    assert len(a) >= 45
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["record", "--input", str(tmp_path / "uart.bin"), "-o", str(out), "--config",
                 str(bad)]) == 2


def test_magnetometer_calibration_reaches_the_board(tmp_path, built):
    """Hard and soft iron on the simulated board (body frame, before the chip's
    mounting), the inverse sent in the CONFIG frame: what the board feeds its filter
    (and the PC logs) is the calibrated field."""
    traj = tmp_path / "static.csv"
    _, _, _, mag, _ = trajectory(traj, seconds=1.5, moving=False)
    soft = np.array([[1.05, 0.02, 0.0], [0.02, 0.97, 0.0], [0.0, 0.0, 1.01]])
    offset = np.array([6.0, -4.0, 2.5])
    board_soft = np.linalg.inv(soft)  # what the board's iron does: m' = soft^-1 m + offset
    out = tmp_path / "cal.csv"
    assert main(["hil", str(traj), "-o", str(out), "--mode", "ekf", "--mag-ref",
                 *map(str, MAG_REF), "--mag-offset", *map(str, offset),
                 "--mag-soft", *map(str, soft.ravel()), "--no-build", "--imu", "ideal",
                 "--board-mag-hard", *map(str, offset),
                 "--board-mag-soft", *map(str, board_soft.ravel())]) == 0
    head, a = read_csv(out)
    lsb = sp.DEFAULT_SCALE["mag_lsb"]
    assert np.all(np.abs(a[:, 7:10] - mag[0]) <= 1.1 * lsb)  # within a count after S
    err = hil.quat_angle_deg(a[:, [head.index(f"ekf_q_{c}") for c in "wxyz"]],
                             hil.truth_at(strapdown_io.load(traj), a[:, 0]))
    assert err.max() < 0.5
    # without the calibration the board's iron shows: the field is off by the offset
    out2 = tmp_path / "uncal.csv"
    assert main(["hil", str(traj), "-o", str(out2), "--mode", "raw", "--mag-ref",
                 *map(str, MAG_REF), "--no-build", "--imu", "ideal",
                 "--board-mag-hard", *map(str, offset),
                 "--board-mag-soft", *map(str, board_soft.ravel())]) == 0
    _, b = read_csv(out2)
    assert np.allclose(b[:, 7:10].mean(0), board_soft @ mag[0] + offset, atol=2 * lsb)


def test_recorder_killed_mid_run_leaves_a_valid_file(tmp_path, built):
    """SIGKILL while recording from a port: the CSV up to the last row is readable by the
    loaders (`strapdown estimate`/`allan` input)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    import tty

    data = board_uart(tmp_path, "ekf", 3.0)
    master, slave = os.openpty()
    tty.setraw(slave)
    out = tmp_path / "killed.csv"
    proc = subprocess.Popen([sys.executable, "-m", "strapdown.cli.main", "record", "--port",
                             os.ttyname(slave), "-o", str(out), "--quiet"])
    try:
        # interpreter start-up (slow on a loaded machine): the recorder creates its CSV,
        # then opens the port (which flushes its input); write only after that
        deadline = time.time() + 30
        while time.time() < deadline and not out.exists():
            time.sleep(0.05)
        time.sleep(0.5)
        for k in range(0, len(data) // 2, 100):
            os.write(master, data[k:k + 100])
            time.sleep(0.005)
        deadline = time.time() + 10
        while time.time() < deadline and (not out.exists() or out.stat().st_size < 2000):
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
        os.close(slave)
    rec = strapdown_io.load(out)
    assert len(rec) >= 10 and np.all(np.isfinite(rec.gyr)) and np.all(np.diff(rec.t) > 0)
