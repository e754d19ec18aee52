"""strapdown record: log the board's stream (serial port or a UART capture) to CSV.

Rows are written and flushed as frames arrive, so a recorder killed mid-run leaves
a valid file up to its last row. The CSV has the canonical columns t, gyr_*, acc_*,
mag_* in SI, calibrated as the board's filter saw them (what `strapdown estimate` and
`strapdown allan` read), the on-board quaternion as <mode>_q_w..z in estimation modes,
seq/status/flags/missed/busy_us, the calibration state of every row (cal_src, cal_hash,
gyr_cal) and the uncalibrated gyr_raw_*/acc_raw_*/mag_raw_*.

Calibration: every frame names the calibration it was made with (hash). A row whose
calibration the recorder does not know yet (it started mid-stream or lost the ACK) is
held back until the STATUS frames have carried it (four of them, about 4 s); rows
still unknown at the end are written with NaN acc/mag (raw columns kept) and counted.
When the calibration changes during a recording (a CALIB, or a reset that boots with
another one) the recorder goes on in a new file, LOG.2.csv, LOG.3.csv ..., and says so:
one column never mixes values of two calibrations.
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
    """Decoder + converter + CSV writer(s) + progress, fed chunk by chunk."""

    def __init__(self, fh, duration=None, progress=True, path=None):
        self.dec = sp.Decoder()
        self.conv = sp.SampleConverter()
        self.out = sp.LogWriter(fh, conv=self.conv)
        self.fh = fh
        self.path = None if path is None else Path(path)
        self.files = [self.path] if path is not None else []
        self.duration = duration
        self.progress = progress
        self.t_first = None
        self.t_last = None
        self.missed = 0
        self.rows = 0
        self.unknown_cal = 0
        self.done = False
        self.notes: list[str] = []
        self._hash = None
        self._pending: list[dict] = []
        self._warned = set()
        self._last_print = 0.0

    def note(self, msg: str) -> None:
        self.notes.append(msg)
        print(("\r" if self.progress else "") + f"strapdown record: {msg}", file=sys.stderr)

    def _frame_info(self, fr) -> None:
        f = fr.fields
        if fr.type == sp.HELLO:
            if self.progress:
                print(f"\rboard: protocol {f['proto']}, firmware {f['fw']}, chips "
                      f"{f['chips']:03b} (mag/gyr/acc), reset cause {f['reset_cause']}",
                      file=sys.stderr)
            if f["proto"] != sp.PROTO_VERSION and "proto" not in self._warned:
                self._warned.add("proto")
                self.note(f"warning: the board speaks protocol {f['proto']}, this recorder "
                          f"{sp.PROTO_VERSION}")
            if f["reset"] & sp.RST_WATCHDOG and self.dec.resets:
                self.note(f"warning: the board was reset by its watchdog "
                          f"({f['wdt_resets']} watchdog resets counted on the board)")
        cfg_default = (fr.type == sp.CONFIG_ACK and f["source"] == "default") or \
                      (fr.type == sp.STATUS and f["cfg_src"] == "default")
        if cfg_default and "cfg" not in self._warned:
            self._warned.add("cfg")
            ref = [round(v, 1) for v in (f.get("mag_ref") or sp.DEFAULT_MAG_REF)]
            self.note(f"warning: the board runs on its built-in defaults (reference field "
                      f"{ref} uT): send the local field with --config")
        if fr.type == sp.CONFIG_ACK and f["result"] not in ("ok", "no frame"):
            self.note(f"warning: the board refused the configuration sent ({f['result']})")
        cal_default = (fr.type == sp.CALIB_ACK and f["source"] == "default") or \
                      (fr.type == sp.STATUS and f["cal_src"] == "default")
        if cal_default and "cal" not in self._warned:
            self._warned.add("cal")
            self.note("warning: the board has no sensor calibration (its defaults: zero "
                      "offsets, identity matrices); see strapdown calibrate / magcal --send")

    def feed(self, data: bytes) -> None:
        for fr in self.dec.feed(data):
            r = self.conv.row(fr)
            if r is None:
                self._frame_info(fr)
                self._flush_pending()
                continue
            if self.t_first is None:
                self.t_first = r["t"]
            if self.duration is not None and r["t"] - self.t_first >= self.duration:
                self.done = True
                break
            self._pending.append(r)
            self._flush_pending()
            self.t_last = r["t"]
            self.missed = r["missed"]
        self.show()

    def _flush_pending(self, final=False) -> None:
        while self._pending:
            r = self._pending[0]
            if not r["cal_known"] and not self.conv.calibrate(r):
                if not final:
                    return
                self.unknown_cal += 1
            self._write(self._pending.pop(0))

    def _write(self, r: dict) -> None:
        h = r["cal_hash"]
        if self._hash is not None and h != self._hash and self.path is not None:
            self._next_file(h)
        self._hash = h
        self.out.write(r)
        self.rows += 1

    def _next_file(self, h: int) -> None:
        n = len(self.files) + 1
        nxt = self.path.with_name(f"{self.path.stem}.{n}{self.path.suffix}")
        try:
            fh = open(nxt, "w", newline="")
        except OSError as e:
            raise InputError(f"cannot write {nxt}: {e.strerror}")
        if self.fh is not None and self.files[-1] != self.path:
            self.fh.close()
        self.note(f"calibration changed ({self._hash:04x} -> {h:04x}, now "
                  f"{self.conv.cals.get(h) is not None and 'known' or 'unknown'}): continuing in {nxt}")
        self.fh = fh
        self.files.append(nxt)
        self.out = sp.LogWriter(fh, conv=self.conv)

    def finish(self) -> None:
        self._flush_pending(final=True)
        if self.unknown_cal:
            self.note(f"warning: {self.unknown_cal} rows written with NaN acc/mag: their "
                      f"calibration never arrived (acc_raw_*/mag_raw_* hold them uncalibrated)")
        if self.fh is not None and self.files and self.files[-1] != self.path:
            self.fh.close()

    def line(self) -> str:
        s = self.dec.stats()
        span = 0.0 if self.t_first is None else self.t_last - self.t_first
        st = self.conv.status or {}
        wdt = self.conv.wdt_resets
        txt = (f"{self.rows} rows, {span:.1f} s; dropped {s['dropped']}, corrupted "
               f"{s['corrupted']}, garbage {s['garbage_bytes']} B, missed deadlines {self.missed}, "
               f"board resets {s['resets']} (watchdog {wdt})")
        if st:
            txt += (f"; board: link errors {st['rx_crc'] + st['rx_bad']}, I2C errors "
                    f"{st['i2c_err']}, bus recoveries {st['bus_recoveries']}")
        return txt

    def show(self, final=False) -> None:
        # a terminal gets one line redrawn twice a second; a pipe or file plain lines
        # every 10 s (no carriage returns in a log)
        now = time.monotonic()
        tty = sys.stderr.isatty()
        if self.progress and (final or now - self._last_print > (0.5 if tty else 10.0)):
            if tty:
                print("\r" + self.line(), end="\n" if final else "", file=sys.stderr, flush=True)
            elif not final:
                print(self.line(), file=sys.stderr, flush=True)
            self._last_print = now


def _load_config(path):
    """The bytes to send after HELLO: a CALIB frame for calibration keys (a whole record:
    parts not given are the identity), then the CONFIG frame; refused before sending
    when the board would refuse it (rate the timer cannot make, singular matrix...)."""
    import json
    try:
        cfg = json.loads(Path(path).read_text())
        if not isinstance(cfg, dict):
            raise ValueError("not a JSON object")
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
        rec = Recorder(fh, args.duration, progress=not args.quiet, path=args.output)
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
        rec.finish()
        rec.show(final=True)
    if rec.rows == 0:
        Path(args.output).unlink(missing_ok=True)  # no empty CSV left behind to be mistaken for a log
        raise InputError("no data frames decoded (wrong baud rate or not the Strapdown firmware?)")
    print(f"strapdown record: {rec.line()} -> {', '.join(map(str, rec.files))}")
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
