"""Calibration on the simulated board (simavr): the hash the board reports is the
host's hash of what it sent, a bad CALIB changes nothing, gyro offsets are measured
at rest, `strapdown calibrate accel --hil` removes accelerometer offsets, and
`strapdown record` knows every row's calibration even when it starts mid-stream."""
import csv
import struct

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strapdown.calibration import accel
from strapdown.board import session as C
from strapdown.board import compare as board_cmp
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.io import serial_protocol as sp

# a real board's published offsets (issue figures): gyro deg/s, accelerometer mg
GYR_OFF = np.radians([-2.9, 6.7, -1.3])
ACC_OFF = np.array([-25.0, 42.0, -125.0]) * 1e-3 * 9.80665
MAG_CAL = {"mag_offset": [6.0, -4.0, 2.5],  # with a mounting rotation: not symmetric
           "mag_matrix": [0.98, 0.17, 0.0, -0.17, 0.98, 0.0, 0.0, 0.0, 1.02]}


def board(tmp_path, uart_in, seconds=3.0, still_after=0.0, gyr_off=None, mode="ekf", reset_at=None):
    """Frames of a run: moving until still_after, then at rest; gyr_off added to what the
    simulated gyro reads."""
    from strapdown.recording import Recording, write_csv
    t = np.arange(0.0, seconds, 1 / 200.0)
    m = np.clip(still_after - t, 0.0, None)  # motion fades out at still_after
    ang = np.column_stack([0.4 + 0.6 * np.sin(1.1 * m), -0.15 + 0.3 * np.sin(0.8 * m),
                           0.3 + 0.4 * np.sin(1.7 * m)])
    R = Rotation.from_euler("ZYX", ang)
    path = tmp_path / "traj.csv"
    C.traj_csv(path, t, R)
    if gyr_off is not None:
        from strapdown import io
        rec = io.load(path)
        write_csv(Recording(rec.t, rec.gyr + gyr_off, rec.acc, rec.mag, rec.q_ref), path)
    data = C.run_harness(mode, path, uart_in, tmp_path, reset_at)
    return data, sp.Decoder().feed(data)


# idle bytes outside a frame (the board's parser skips them): they complete a cut-short
# frame so that the next one is seen (the board does not rescan)
FILL = b"\0" * 200


def cfg(mode="ekf", **kw):
    return sp.config_frame(dict({"mode": mode, "rate_hz": 50, "mag_ref": C.SIM_MAG_REF}, **kw))


def test_reported_hash_is_the_hash_of_what_was_sent(tmp_path, built):
    cal = dict(sp.default_calib(), acc_offset=list(ACC_OFF), **MAG_CAL,
               gyr_matrix=[1.02, 0.006, 0, -0.004, 0.99, 0, 0, 0.003, 1.01])
    want = sp.calib_hash(cal)
    _, frames = board(tmp_path, sp.calib_frame(cal) + cfg(), seconds=8.0)  # six STATUS
    acks = [f.fields for f in frames if f.type == sp.CALIB_ACK]
    assert acks[0]["result"] == "ok" and acks[0]["source"] == "host" and acks[0]["hash"] == want
    assert acks[0]["record"] == sp.pack_calib(cal)  # the board holds exactly what was sent
    st = [f.fields for f in frames if f.type == sp.STATUS]
    assert len(st) >= sp.CAL_CHUNKS and all(s["cal_hash"] == want and s["cal_src"] == "host"
                                            for s in st)
    # the chunks are the record
    chunks = {s["chunk"]: s["data"] for s in st}
    assert b"".join(chunks[k] for k in range(sp.CAL_CHUNKS)) == sp.pack_calib(cal)
    est = [f.fields for f in frames if f.type == sp.EST]
    assert est and all(e["cal_hash"] == want for e in est)


def test_bad_calib_frames_change_nothing(tmp_path, built):
    """After a good CALIB (A): one with a flipped bit (CRC), one singular (valid CRC, det 0
    of the magnetometer's matrix), one with a singular gyro matrix, one with NaN, one cut
    short, each on its own boot: the board keeps A throughout, counts the bad one and ACKs
    a refused one with A's hash. (Unpacking into the calibration in use before checking
    the matrices fails the record checks here and in test_protocol.c: tried.) The frames go
    in the start-up window, one bad frame per boot after idle bytes: simavr 1.6 loses
    PC->board bytes while the firmware transmits (see docs/firmware.md), and a 160-byte
    CALIB_ACK is long enough that a frame sent right behind the one it answers is lost."""
    a = dict(sp.default_calib(), **MAG_CAL)
    good = sp.calib_frame(a)
    flipped = bytearray(sp.calib_frame(dict(a, acc_offset=[1.0, 0, 0])))
    flipped[40] ^= 0x04
    rec = sp.pack_calib(a)
    sing = rec[:4 * 21] + rec[4 * 18:4 * 21] * 2 + rec[4 * 27:]  # mag matrix rows 1 = 2
    gsing = rec[:4 * 27] + bytes(4 * 9)  # gyro matrix all zero
    nan = bytearray(rec)
    nan[4 * 4:4 * 5] = struct.pack("<f", float("nan"))
    short = sp.calib_frame(dict(a, acc_offset=[2.0, 0, 0]))[:-30]
    h = sp.calib_hash(a)
    n = sp.CAL_CHUNK
    cases = [(bytes(flipped), [], 1, 0), (sp.encode_frame(sp.CALIB, 0, 0, b"\0\0" + sing),
                                         ["singular matrix"], 0, 1),
             (sp.encode_frame(sp.CALIB, 0, 0, b"\0\0" + gsing), ["singular matrix"], 0, 1),
             (sp.encode_frame(sp.CALIB, 0, 0, b"\0\0" + bytes(nan)), ["bad field"], 0, 1),
             (short, [], 1, 0)]
    for bad, refused, crc, rx_bad in cases:
        data, frames = board(tmp_path, good + FILL + bad + FILL + cfg(), seconds=2.0)
        acks = [f.fields for f in frames if f.type == sp.CALIB_ACK]
        assert [x["result"] for x in acks] == ["ok", *refused, "ok"]
        assert next(f.fields for f in frames if f.type == sp.CONFIG_ACK)["source"] == "frame"
        assert all(x["hash"] == h and x["record"] == rec for x in acks)
        st = [f.fields for f in frames if f.type == sp.STATUS]
        assert st and all(s["cal_hash"] == h for s in st)
        assert all(s["data"] == rec[n * s["chunk"]:n * (s["chunk"] + 1)] for s in st)
        assert (st[-1]["rx_crc"], st[-1]["rx_bad"]) == (crc, rx_bad)
        est = [f.fields for f in frames if f.type == sp.EST]
        assert all(e["cal_hash"] == h for e in est)


def test_gyro_offsets_measured_at_rest(tmp_path, built):
    """Still at start-up: the board measures the offsets (gyr_cal 'startup') and the
    rows' gyro is zero; moving at start-up: it keeps the stored (here zero) offsets and
    says so; ekf (no bias state) refreshes them when it comes to rest, ekf_rw does not."""
    lsb = sp.DEFAULT_SCALE["gyr_lsb"]
    data, frames = board(tmp_path, cfg(), seconds=4.0, gyr_off=GYR_OFF)
    rows, _, _ = board_cmp.decode(data)
    # the first 16 samples (0.32 s at 50 Hz) are the first still window, three more refine
    # the start-up offsets; ekf then refreshes at rest (windows of 64 samples)
    assert [r["gyr_cal"] for r in rows[:16]] == ["zero"] * 16 and rows[16]["gyr_cal"] == "startup"
    assert rows[-1]["gyr_cal"] == "rest"
    assert np.allclose(np.array(rows[-1]["gyr_off16"]) / 16 * lsb, GYR_OFF, atol=lsb)
    g = np.array([r["gyr"] for r in rows[16:]])
    assert len(g) > 50 and np.abs(g).max() <= lsb
    assert [f.fields["gyr_cal"] for f in frames if f.type == sp.STATUS][-1] == "rest"
    # moving at start-up, then still from 1.5 s
    for mode, want in (("ekf", "rest"), ("ekf_rw", "zero")):
        data, frames = board(tmp_path, cfg(mode), seconds=3.5, still_after=1.5, gyr_off=GYR_OFF)
        rows, _, _ = board_cmp.decode(data)
        assert rows[5]["gyr_cal"] == "zero"  # not still: nothing measured, and it says so
        # a refresh moves the offsets by at most 0.3 deg/s, 1 deg/s in all, from the
        # start-up ones (here none: zero): the 6.7 deg/s offset is not taken at rest
        assert rows[-1]["gyr_cal"] == "zero", mode
    # a small drift after a good start-up is followed: 0.2 deg/s more on x after 1.5 s
    t_drift = np.radians([0.2, 0.0, 0.0])
    from strapdown.recording import Recording, write_csv
    data, frames = board(tmp_path, cfg(), seconds=3.5, gyr_off=GYR_OFF)
    rows0, _, _ = board_cmp.decode(data)
    traj = tmp_path / "traj.csv"
    from strapdown import io
    rec = io.load(traj)
    gyr = rec.gyr + np.where(rec.t[:, None] > 1.2, t_drift, 0.0)
    write_csv(Recording(rec.t, gyr, rec.acc, rec.mag, rec.q_ref), traj)
    rows = board_cmp.decode(C.run_harness("ekf", traj, cfg(), tmp_path))[0]
    assert rows[-1]["gyr_cal"] == "rest"
    assert np.allclose(np.array(rows[-1]["gyr_off16"]) / 16 * lsb, GYR_OFF + t_drift, atol=lsb)


def test_calibrate_accel_on_the_simulated_board(tmp_path, built, capsys):
    """The published ADXL345 offsets (-25, +42, -125 mg) and 2-3 % sensitivity errors on
    the simulated accelerometer: after `strapdown calibrate accel --hil` the board's tilt
    error at rest is <= 0.5 deg (before: ~4 deg), also after a reset (EEPROM)."""
    out = tmp_path / "acc.json"
    rc = main(["calibrate", "accel", "--hil", "--imu", "ideal", "--sim-acc-offset", *map(str, ACC_OFF),
               "--sim-acc-scale", "1.02", "0.97", "1.01", "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    import re
    m = re.search(r"tilt error at rest: ([\d.]+) deg before, ([\d.]+) deg after; after a reset "
                  r"\(calibration from eeprom\): ([\d.]+) deg", text)
    assert m, text
    before, after, after_reset = map(float, m.groups())
    assert before > 2.0 and after <= 0.5 and after_reset <= 0.5
    import json
    d = json.loads(out.read_text())
    assert np.allclose(d["acc_offset"], ACC_OFF, atol=0.02)
    assert np.allclose(np.diag(np.reshape(d["acc_matrix"], (3, 3))), [1 / 1.02, 1 / 0.97, 1 / 1.01],
                       atol=2e-3)


def test_calibrate_accel_refuses_bad_poses():
    """Not still, too few positions, a singular or inconsistent fit: one InputError each."""
    g = accel.G
    faces = np.array([f for _, f in accel.FACES], float)
    rng = np.random.default_rng(0)
    assert accel.stillness(rng.normal(0, 0.01, (50, 3)) + [0, 0, g]) is None
    assert "not still" in accel.stillness(rng.normal(0, 0.5, (50, 3)) + [0, 0, g])
    assert "valid samples" in accel.stillness(np.zeros((5, 3)))
    with pytest.raises(InputError, match="too few positions"):
        accel.fit(g * faces[:5])
    with pytest.raises(InputError, match="too few positions: no pose with -y"):
        accel.fit(g * np.vstack([faces[:5], faces[4]]))
    with pytest.raises(InputError, match="poses disagree"):
        accel.fit(g * faces * np.array([[1.0], [1], [1], [1], [1.3], [1]]) , faces, "full")
    with pytest.raises(InputError, match="singular"):
        accel.fit(g * faces, np.tile(faces[:1], (6, 1)), "full")
    with pytest.raises(InputError, match="tolerances"):
        accel.fit(1.5 * g * faces)
    fit = accel.fit(g * faces * 1.01 + [0.1, -0.2, 0.3])
    assert np.allclose(fit["acc_offset"], [0.1, -0.2, 0.3]) and fit["residual_rms"] < 1e-9


def read_log(path):
    with open(path) as fh:
        r = [r for r in csv.reader(fh) if r and not r[0].startswith('#')]  # header lines
    return r[0], np.array(r[1:], float)


def test_record_mid_stream_learns_the_calibration(tmp_path, built, capsys):
    """A capture cut after the ACKs (a recorder started late): the rows' calibration is
    learned from four STATUS frames, the held-back rows are then written calibrated,
    equal to the full capture's rows; a calibration change during the recording (here a
    reset into the EEPROM's calibration, the host's was not saved) starts a new file."""
    cal = dict(sp.default_calib(), acc_offset=list(ACC_OFF), **MAG_CAL)
    data, frames = board(tmp_path, sp.calib_frame(cal) + cfg(), seconds=7.0)
    full = tmp_path / "full.bin"
    full.write_bytes(data)
    cut_at = data.index(bytes(sp.encode_frame(sp.EST, 0, 0, b"\0" * 50)[:3]), 400)
    late = tmp_path / "late.bin"
    late.write_bytes(data[cut_at + 5:])  # mid-frame, after HELLO and both ACKs
    a_csv, b_csv = tmp_path / "full.csv", tmp_path / "late.csv"
    assert main(["record", "--input", str(full), "-o", str(a_csv), "--quiet"]) == 0
    assert main(["record", "--input", str(late), "-o", str(b_csv), "--quiet"]) == 0
    head, a = read_log(a_csv)
    _, b = read_log(b_csv)
    seq = head.index("seq")
    assert len(b) > 250 and set(b[:, seq]) <= set(a[:, seq])
    ia = {int(s): i for i, s in enumerate(a[:, seq])}
    ref = a[[ia[int(s)] for s in b[:, seq]]]
    assert np.all(np.isfinite(b[:, 4:10]))  # acc, mag: calibrated, none left unknown
    assert np.allclose(b[:, 1:10], ref[:, 1:10])
    assert np.all(b[:, head.index("cal_hash")] == sp.calib_hash(cal))
    assert np.all(b[:, head.index("cal_src")] == 2)  # host
    # the calibration changes mid-recording: a second file, never mixed
    data, _ = board(tmp_path, sp.calib_frame(cal) + cfg(save=1), seconds=4.0, reset_at=1.5)
    cap = tmp_path / "two.bin"
    cap.write_bytes(data)
    out = tmp_path / "two.csv"
    assert main(["record", "--input", str(cap), "-o", str(out), "--quiet"]) == 0
    assert "calibration changed" in capsys.readouterr().err
    h1, x1 = read_log(out)
    h2, x2 = read_log(tmp_path / "two.2.csv")
    assert set(x1[:, h1.index("cal_hash")]) == {sp.calib_hash(cal)}
    assert set(x2[:, h2.index("cal_hash")]) == {sp.calib_hash(sp.default_calib())}
    assert set(x2[:, h2.index("cal_src")]) == {0}


def test_record_warns_on_built_in_defaults(tmp_path, built, capsys):
    data, _ = board(tmp_path, b"", seconds=2.0)  # nothing sent: defaults
    cap = tmp_path / "d.bin"
    cap.write_bytes(data)
    assert main(["record", "--input", str(cap), "-o", str(tmp_path / "d.csv"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "built-in defaults (reference field [20.0, 0.0, 45.0] uT)" in err
    assert "no sensor calibration" in err


def test_calibrate_accel_on_the_published_chips(tmp_path, built, capsys):
    """The harness's own imperfect chips (preset 'published': a real board's offsets,
    sensitivity and cross-axis errors, noise): the six-position calibration brings the
    board's tilt at rest to <= 0.5 deg."""
    import re
    if "--imu" not in C.harness_options("ekf"):
        pytest.fail("this harness has no imperfect chips (--imu)")
    assert main(["calibrate", "accel", "--hil", "--imu", "published"]) == 0
    text = capsys.readouterr().out
    m = re.search(r"tilt error at rest: ([\d.]+) deg before, ([\d.]+) deg after; after a reset "
                  r"\(calibration from eeprom\): ([\d.]+) deg", text)
    assert m, text
    before, after, after_reset = map(float, m.groups())
    assert before > 2.0 and after <= 0.5 and after_reset <= 0.5
