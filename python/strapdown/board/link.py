"""A streaming board on a byte channel (a serial port, the simulated board's UART): the
frames decoded as they come, the calibration in use asked for, a CALIB sent until its
acknowledgement carries the hash of what was sent."""
from __future__ import annotations

import time

from ..errors import InputError
from ..io import serial_protocol as sp

ACK_TIMEOUT_S = 2.0
SEND_TRIES = 3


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
        raise InputError("pyserial is needed to talk to a board (pip install pyserial)")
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
