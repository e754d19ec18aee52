"""strapdown record: log the board's stream (serial port or a UART capture) to CSV.

Rows are written and flushed as frames arrive, so a recorder killed mid-run leaves
a valid file up to its last row. The CSV has the canonical columns t, gyr_*, acc_*,
mag_* in SI (what `strapdown estimate` and `strapdown allan` read), the on-board
quaternion as <mode>_q_w..z in estimation modes, and seq/status/flags/missed/busy_us.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import InputError
from ..io import serial_protocol as sp


def add_parser(sub) -> None:
    p = sub.add_parser("record", help="record the board's binary stream to CSV",
                       description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help="serial port, e.g. /dev/ttyACM0")
    src.add_argument("--input", metavar="UART.bin", help="decode a capture instead of a port")
    p.add_argument("--baud", type=int, default=115200)
    p.add_argument("-o", "--output", required=True, help="CSV to write")
    p.add_argument("--duration", type=float, help="stop after S seconds of board time")
    p.add_argument("--config", metavar="JSON",
                   help="configuration to send at start-up (keys of docs/protocol.md: mode, "
                        "rate_hz, mag_ref, mag_offset, mag_soft, ...); the board waits 1 s for it")
    p.add_argument("--quiet", action="store_true", help="no live progress line")
    p.set_defaults(func=run)


class Recorder:
    """Decoder + converter + CSV writer + progress, fed chunk by chunk."""

    def __init__(self, fh, duration=None, progress=True):
        self.dec = sp.Decoder()
        self.conv = sp.SampleConverter()
        self.out = sp.LogWriter(fh)
        self.duration = duration
        self.progress = progress
        self.t_first = None
        self.t_last = None
        self.missed = 0
        self.done = False
        self._last_print = 0.0

    def feed(self, data: bytes) -> None:
        for fr in self.dec.feed(data):
            r = self.conv.row(fr)
            if r is None:
                if fr.type == sp.HELLO and self.progress:
                    f = fr.fields
                    print(f"\rboard: protocol {f['proto']}, firmware {f['fw']}, chips "
                          f"{f['chips']:03b} (mag/gyr/acc)", file=sys.stderr)
                continue
            if self.t_first is None:
                self.t_first = r["t"]
            if self.duration is not None and r["t"] - self.t_first >= self.duration:
                self.done = True
                break
            self.out.write(r)
            self.t_last = r["t"]
            self.missed = r["missed"]
        self.show()

    def line(self) -> str:
        s = self.dec.stats()
        span = 0.0 if self.t_first is None else self.t_last - self.t_first
        return (f"{self.out.rows} rows, {span:.1f} s; dropped {s['dropped']}, corrupted "
                f"{s['corrupted']}, garbage {s['garbage_bytes']} B, missed deadlines {self.missed}")

    def show(self, final=False) -> None:
        now = time.monotonic()
        if self.progress and (final or now - self._last_print > 0.5):
            print("\r" + self.line(), end="\n" if final else "", file=sys.stderr, flush=True)
            self._last_print = now


def _load_config(path):
    import json
    try:
        cfg = json.loads(Path(path).read_text())
        return sp.config_frame(cfg)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise InputError(f"{path}: not a usable configuration ({e})")


def run(args) -> int:
    cfg_frame = _load_config(args.config) if args.config else None
    if args.duration is not None and not args.duration > 0:
        raise InputError("--duration must be positive")
    try:
        fh = open(args.output, "w", newline="")
    except OSError as e:
        raise InputError(f"cannot write {args.output}: {e.strerror}")
    with fh:
        rec = Recorder(fh, args.duration, progress=not args.quiet)
        try:
            if args.input:
                try:
                    data = Path(args.input).read_bytes()
                except OSError as e:
                    raise InputError(f"cannot read {args.input}: {e.strerror}")
                for k in range(0, len(data), 4096):
                    rec.feed(data[k:k + 4096])
                    if rec.done:
                        break
            else:
                _from_port(args, rec, cfg_frame)
        except KeyboardInterrupt:
            pass  # rows so far are on disk
        rec.show(final=True)
    if rec.out.rows == 0:
        Path(args.output).unlink(missing_ok=True)  # no empty CSV left behind to be mistaken for a log
        raise InputError("no data frames decoded (wrong baud rate or not the Strapdown firmware?)")
    print(f"strapdown record: {rec.line()} -> {args.output}")
    return 0


def _from_port(args, rec: Recorder, cfg_frame) -> None:
    try:
        import serial
    except ImportError:
        raise InputError("pyserial is needed for --port (pip install pyserial)")
    try:
        port = serial.Serial(args.port, args.baud, timeout=0.1)
    except (serial.SerialException, ValueError) as e:
        raise InputError(f"cannot open {args.port}: {e}")
    with port:
        if cfg_frame is not None:
            # opening the port resets an Uno: wait for its HELLO, then configure
            t_end = time.monotonic() + 5.0
            dec = sp.Decoder()
            pending = b""
            while time.monotonic() < t_end:
                chunk = port.read(256)
                pending += chunk
                if any(f.type == sp.HELLO for f in dec.feed(chunk)):
                    port.write(cfg_frame)
                    break
            rec.feed(pending)
        while not rec.done:
            try:
                chunk = port.read(max(1, port.in_waiting or 1))
            except serial.SerialException as e:
                raise InputError(f"{args.port}: {e}")
            if chunk:
                rec.feed(chunk)
