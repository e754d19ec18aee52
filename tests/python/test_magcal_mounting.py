"""The magnetometer's mounting rotation from the accelerometer (magcal.align), the full
3x3 in magcal's output, and the host side of sending a calibration to a board
(retries on a lost ACK, the hash check, a refusal)."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strapdown.calibration import magcal
from strapdown.board import link
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.io import serial_protocol as sp

G = 9.80665
FIELD = np.array([17.0, -6.5, -13.9])  # uT NED
MOUNT = Rotation.from_rotvec(np.radians([3.0, -5.0, 6.0]))  # magnetometer -> body
SOFT = np.array([[1.08, 0.03, -0.02], [0.03, 0.95, 0.01], [-0.02, 0.01, 1.02]])
HARD = np.array([12.0, -7.5, 30.0])


def log(n=3000, seed=0, noise=0.05):
    """Slowly turned through all orientations: body-frame acc (at rest) and the raw
    magnetometer as a chip mounted with MOUNT, soft and hard iron would read it."""
    rng = np.random.default_rng(seed)
    R = Rotation.random(n, random_state=seed)  # body -> NED, static samples
    acc = R.inv().apply([0.0, 0.0, -G]) + rng.normal(0, 0.02, (n, 3))
    m_body = R.inv().apply(FIELD)
    raw = (np.linalg.inv(SOFT) @ MOUNT.inv().apply(m_body).T).T + HARD
    return acc, raw + rng.normal(0, noise, (n, 3)), m_body


def angle_deg(a, b):
    c = np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def test_align_recovers_the_mounting_rotation():
    acc, raw, m_body = log()
    cal = magcal.fit(raw, field_uT=np.linalg.norm(FIELD))
    sym = magcal.apply(cal, raw)
    err_sym = angle_deg(sym, m_body)
    full = magcal.align(cal, acc, raw)
    err = angle_deg(magcal.apply(full, raw), m_body)
    # the symmetric solution leaves the mounting (8.4 deg) in; the rotation removes it
    assert np.median(err_sym) > 5.0
    assert np.median(err) < 0.3 and np.percentile(err, 99) < 0.8
    assert not np.allclose(full.matrix, full.matrix.T, atol=1e-3)  # a real 3x3, not symmetric
    assert full.quality["rotation_deg"] == pytest.approx(np.degrees(MOUNT.magnitude()), abs=0.5)
    # the board's form: mag = M (raw - b) with M = rotation @ soft_iron
    assert np.allclose(magcal.apply(full, raw), (raw - full.hard_iron) @ full.matrix.T)


def test_align_refuses_what_the_log_cannot_determine():
    acc, raw, _ = log()
    cal = magcal.fit(raw, field_uT=np.linalg.norm(FIELD))
    with pytest.raises(InputError, match="quasi-static"):
        magcal.align(cal, np.full_like(acc, np.nan), raw)
    with pytest.raises(InputError, match="quasi-static"):
        magcal.align(cal, acc * 1.2, raw)  # moving: |acc| never near g
    # one orientation only: gravity fixed in the body, the rotation is not determined
    with pytest.raises(InputError, match="not determined"):
        magcal.align(cal, np.tile([0, 0, G], (len(acc), 1)), raw)


def test_magcal_cli_writes_the_full_matrix(tmp_path, capsys):
    acc, raw, _ = log(n=1500)
    t = np.arange(len(acc)) / 50.0
    p = tmp_path / "turn.csv"
    np.savetxt(p, np.column_stack([t, np.zeros((len(t), 3)), acc, raw]), delimiter=",",
               header="t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z", comments="")
    out = tmp_path / "cal.json"
    assert main(["magcal", str(p), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "mounting" in text and "mag matrix" in text
    d = json.loads(out.read_text())
    M = np.array(d["mag_matrix"])
    assert np.allclose(M, np.array(d["rotation"]) @ np.array(d["soft_iron"]))
    assert not np.allclose(M, M.T, atol=1e-3)
    back = magcal.load(out)
    assert np.allclose(back.matrix, M)
    # no static accelerometer sample (always moving): symmetric only, and it says so
    np.savetxt(p, np.column_stack([t, np.zeros((len(t), 3)), 1.3 * acc, raw]),
               delimiter=",", header="t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z",
               comments="")
    assert main(["magcal", str(p), "-o", str(out)]) == 0
    assert "symmetric soft iron only" in capsys.readouterr().err
    d = json.loads(out.read_text())
    assert np.allclose(d["rotation"], np.eye(3))


class FakeBoard:
    """A byte channel answering CALIB frames like the firmware's on_calib (Python model of
    it): drops the first `lose` replies, or answers with a wrong hash."""

    def __init__(self, lose=0, wrong_hash=False):
        self.out = b""
        self.lose = lose
        self.wrong = wrong_hash
        self.dec = sp.Decoder()
        self.seq = 0
        self.cal = sp.pack_calib(sp.default_calib())
        self.received = 0

    def write(self, b):
        for f in self.dec.feed(b):
            if f.type != sp.CALIB:
                continue
            self.received += 1
            rec = f.payload[2:]
            try:
                sp.pack_calib(sp.unpack_calib(rec))
                res = 0
                self.cal = rec
            except InputError:
                res = 4
            h = sp.crc16(self.cal) ^ (1 if self.wrong else 0)
            reply = sp.encode_frame(sp.CALIB_ACK, self.seq, 0,
                                    bytes([res, 2]) + h.to_bytes(2, "little") + self.cal)
            self.seq += 1
            if self.lose:
                self.lose -= 1
            else:
                self.out += reply

    def read(self, n):
        b, self.out = self.out[:n], self.out[n:]
        return b


def test_sending_a_calibration_checks_the_ack(monkeypatch):
    monkeypatch.setattr(link, "ACK_TIMEOUT_S", 0.05)
    cal = dict(sp.default_calib(), mag_offset=[1.0, 2.0, 3.0])
    fb = FakeBoard(lose=1)
    ack = link.Board(fb).send_calib(cal, save=True)  # the first ACK is lost: sent again
    assert ack["hash"] == sp.calib_hash(cal) and fb.received == 2
    with pytest.raises(InputError, match="not confirmed"):
        link.Board(FakeBoard(wrong_hash=True)).send_calib(cal, save=True)
    with pytest.raises(InputError, match="no acknowledgement"):
        link.Board(FakeBoard(lose=99)).send_calib(cal, save=True)
    with pytest.raises(InputError, match="singular"):  # refused before sending
        link.Board(FakeBoard()).send_calib(dict(cal, mag_matrix=[0.0] * 9), save=True)


class PoseBoard(FakeBoard):
    """A streaming board held in the pose the user was last asked for (gyro_matrix.SESSION):
    RAW frames of that face up (with an accelerometer offset and scale error); when the
    pose changes, a one-second quarter turn about the axis the two faces share, read by a
    gyro with a sensitivity/cross-axis matrix GS; answering CALIB."""

    OFF = np.array([-0.245, 0.412, -1.226])
    SCALE = np.array([1.02, 0.97, 1.01])
    GS = np.array([[1.02, 0.006, 0.0], [-0.004, 0.985, 0.003], [0.0, 0.005, 1.01]])
    TURN = 50  # frames (1 s at 50 Hz)

    def __init__(self, shaky_pose=None, jumps=False):
        super().__init__()
        from strapdown.calibration import gyro_matrix
        self.jumps = jumps  # the next pose at once, without a turn the gyro sees
        self.ups = [np.array(u, float) for _, u in gyro_matrix.SESSION]
        self.pose = self.shown = 0
        self.R, _ = Rotation.align_vectors([[0, 0, -1.0]], [self.ups[0]])
        self.turn = 0
        self.shaky = shaky_pose
        self.rng = np.random.default_rng(3)
        self.out = sp.encode_frame(sp.CALIB_ACK, 0, 0, bytes([0, 0]) + sp.calib_hash(
            sp.default_calib()).to_bytes(2, "little") + self.cal)
        self.t = 0

    def read(self, n):
        if not self.out:
            w = np.zeros(3)
            if self.turn == 0 and self.pose != self.shown:
                k = min(self.pose, len(self.ups) - 1)
                self.u = np.cross(self.ups[k], self.ups[self.shown]) * (np.pi / 2)
                self.turn, self.shown = self.TURN, k
                if self.jumps:
                    self.R, self.turn = self.R * Rotation.from_rotvec(self.u), 0
            if self.turn:
                w = self.u / (self.TURN * 0.02)
                self.R = self.R * Rotation.from_rotvec(w * 0.02)
                self.turn -= 1
            up = self.R.inv().apply([0, 0, -1.0])
            a = (G * up * self.SCALE + self.OFF + self.rng.normal(0, 0.03, 3))
            if self.pose == self.shaky:
                a += self.rng.normal(0, 1.0, 3)
            c = np.round(a / sp.DEFAULT_SCALE["acc_lsb"]).astype(int)
            g = np.round(self.GS @ w / sp.DEFAULT_SCALE["gyr_lsb"]).astype(int)
            pl = struct.pack("<BH9hBH3h", 0, 0, *c, *g, 200, 0, 400, 0,
                             sp.calib_hash(sp.default_calib()), 0, 0, 0)
            self.seq += 1
            self.t += 20000
            self.out = sp.encode_frame(sp.RAW, self.seq, self.t, pl)
        return super().read(n)


class Stdin:
    def __init__(self, board):
        self.board = board
        self.n = 0

    def readline(self):  # Enter: the board is now in the next pose
        self.board.pose = self.n
        self.n += 1
        return "\n"


import struct  # noqa: E402


@pytest.mark.parametrize("shaky", [None, 2, "jumps"])
def test_calibrate_accel_from_a_port(monkeypatch, tmp_path, capsys, shaky):
    """The guided procedure over a (scripted) board: seven prompts, each pose averaged, the
    fit sent with the board's other calibration kept and confirmed by the ACK hash; a
    pose that is not still is a one-line error and nothing is sent."""
    fb = PoseBoard(shaky_pose=shaky if shaky != "jumps" else None, jumps=shaky == "jumps")

    class Port:
        def __enter__(self):
            return self

        def __exit__(self, *a):
            return False

    import strapdown.cli.calibrate as cli_cal
    monkeypatch.setattr(cli_cal, "open_board", lambda port, baud=115200: (link.Board(fb), Port()))
    monkeypatch.setattr(link, "ACK_TIMEOUT_S", 0.2)
    monkeypatch.setattr("sys.stdin", Stdin(fb))
    out = tmp_path / "acc.json"
    rc = main(["calibrate", "accel", "--port", "/dev/fake", "--pose-s", "1.0", "-o", str(out)])
    cap = capsys.readouterr()
    if shaky == "jumps":  # poses without the turns between them: the gyro matrix is refused
        assert rc == 2 and "too few turns" in cap.err and fb.received == 0
        assert len(cap.err.strip().splitlines()[-1]) < 200 and "Traceback" not in cap.err
        return
    if shaky is not None:
        assert rc == 2 and "not still enough" in cap.err and fb.received == 0
        return
    assert rc == 0, cap.err
    assert cap.err.count("axis up, hold it still") == 7 and fb.received == 1
    d = json.loads(out.read_text())
    assert np.allclose(d["acc_offset"], PoseBoard.OFF, atol=0.03)
    assert np.allclose(np.diag(np.reshape(d["acc_matrix"], (3, 3))), 1 / PoseBoard.SCALE, atol=3e-3)
    sent = sp.unpack_calib(fb.cal)
    assert np.allclose(sent["acc_offset"], d["acc_offset"], atol=1e-6)
    # the gyro matrix from the turns the board was read through (a session read only at
    # the poses has no turns: "too few turns")
    assert np.abs(np.reshape(sent["gyr_matrix"], (3, 3)) - np.linalg.inv(PoseBoard.GS)).max() < 2e-3
    assert sent["mag_matrix"] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]  # the rest kept
