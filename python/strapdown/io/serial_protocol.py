"""PC side of the board's binary protocol (docs/protocol.md; C twin: src/sd_protocol.c).

Frame: A5 5A | type u8 | len u8 | seq u16 | t_us u32 | payload | crc16, little-endian,
CRC-16/CCITT-FALSE over type..payload (binascii.crc_hqx with init 0xFFFF).

`Decoder.feed(bytes)` returns the complete, CRC-checked frames and never raises on
bad input: garbage is skipped byte by byte until the next valid frame, corrupted
frames (bad CRC) and dropped frames (gaps in the sequence number) are counted.
"""
from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass, field

import numpy as np

SYNC = b"\xa5\x5a"
HEADER = 10
OVERHEAD = 12
PROTO_VERSION = 1

HELLO, CONFIG, CONFIG_ACK, RAW, EST = 0x01, 0x02, 0x03, 0x10, 0x11
PAYLOAD_LEN = {HELLO: 20, CONFIG: 102, CONFIG_ACK: 103, RAW: 21, EST: 41}
TYPE_NAMES = {HELLO: "hello", CONFIG: "config", CONFIG_ACK: "config_ack", RAW: "raw", EST: "est"}

# protocol mode ids; the firmware's table (examples/strapdown_imu/modes.c) maps them
MODES = {"raw": 0, "ekf": 1, "ekf_rw": 2, "mekf": 3}
MODE_NAMES = {v: k for k, v in MODES.items()}
CONFIG_SOURCES = {0: "default", 1: "frame", 2: "eeprom"}

# status bits of RAW/EST frames
ST_ACC_ERR, ST_GYR_ERR, ST_MAG_ERR, ST_MAG_OVF = 0x01, 0x02, 0x04, 0x08

_CFG_FLOATS = [("mag_ref", 3), ("mag_offset", 3), ("mag_soft", 9), ("gyr_noise", 3),
               ("bias_rw", 3), ("meas_var", 1), ("p0", 1), ("p0_bias", 1)]


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(bytes(data), 0xFFFF)


def encode_frame(ftype: int, seq: int, t_us: int, payload: bytes) -> bytes:
    body = struct.pack("<BBHI", ftype, len(payload), seq & 0xFFFF, t_us & 0xFFFFFFFF) + bytes(payload)
    return SYNC + body + struct.pack("<H", crc16(body))


def default_config() -> dict:
    """The firmware's defaults (sd_proto_config_defaults); filter parameters 0 = on-board default."""
    return {"mode": "ekf", "triad_method": 0, "rate_hz": 50, "save": 0, "frame": 0,
            "mag_ref": [20.0, 0.0, 45.0], "mag_offset": [0.0, 0.0, 0.0],
            "mag_soft": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], "gyr_noise": [0.0, 0.0, 0.0],
            "bias_rw": [0.0, 0.0, 0.0], "meas_var": 0.0, "p0": 0.0, "p0_bias": 0.0}


def pack_config(cfg: dict) -> bytes:
    c = default_config()
    c.update(cfg)
    mode = MODES[c["mode"]] if isinstance(c["mode"], str) else int(c["mode"])
    out = struct.pack("<BBHBB", mode, int(c["triad_method"]), int(c["rate_hz"]), int(c["save"]),
                      int(c["frame"]))
    for name, n in _CFG_FLOATS:
        v = np.atleast_1d(np.asarray(c[name], float)).ravel()
        if v.size != n:
            raise ValueError(f"config {name} needs {n} values")
        if not np.all(np.isfinite(v)):  # the board would take NaN into its filter state
            raise ValueError(f"config {name} must be finite numbers")
        out += struct.pack(f"<{n}f", *v)
    return out


def unpack_config(p: bytes) -> dict:
    mode, method, rate, save, frame = struct.unpack_from("<BBHBB", p, 0)
    c = {"mode": MODE_NAMES.get(mode, mode), "triad_method": method, "rate_hz": rate,
         "save": save, "frame": frame}
    off = 6
    for name, n in _CFG_FLOATS:
        v = list(struct.unpack_from(f"<{n}f", p, off))
        off += 4 * n
        c[name] = v[0] if n == 1 else v
    return c


def config_frame(cfg: dict, seq: int = 0) -> bytes:
    return encode_frame(CONFIG, seq, 0, pack_config(cfg))


@dataclass
class Frame:
    type: int
    seq: int
    t_us: int
    payload: bytes
    fields: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return TYPE_NAMES.get(self.type, hex(self.type))


def _decode_fields(ftype: int, p: bytes) -> dict:
    if ftype == HELLO:
        proto, fw, chips, modes, f_cpu, a, g, m = struct.unpack("<BBBBIfff", p)
        return {"proto": proto, "fw": fw, "chips": chips, "modes": modes, "f_cpu": f_cpu,
                "acc_lsb": a, "gyr_lsb": g, "mag_lsb": m}
    if ftype == CONFIG:
        return unpack_config(p)
    if ftype == CONFIG_ACK:
        d = unpack_config(p[1:])
        d["source"] = CONFIG_SOURCES.get(p[0], p[0])
        return d
    if ftype == RAW:
        status, missed = struct.unpack_from("<BH", p, 0)
        return {"status": status, "missed": missed, "counts": struct.unpack_from("<9h", p, 3)}
    if ftype == EST:
        status, flags, mode, missed, busy = struct.unpack_from("<BBBHH", p, 0)
        return {"status": status, "flags": flags, "mode": MODE_NAMES.get(mode, mode),
                "missed": missed, "busy_us": busy, "counts": struct.unpack_from("<9h", p, 7),
                "q": struct.unpack_from("<4f", p, 25)}
    return {}


class Decoder:
    """Streaming decoder: feed() any chunks, get whole valid frames back."""

    def __init__(self):
        self.buf = bytearray()
        self.frames = 0
        self.crc_errors = 0      # frames whose CRC failed (corrupted)
        self.garbage_bytes = 0   # bytes skipped while hunting for a frame
        self.dropped = 0         # frames missing according to the sequence numbers
        self.resets = 0          # sequence restarts (a board reset)
        self.bytes_in = 0
        self._last_seq = None

    def feed(self, data: bytes) -> list[Frame]:
        self.bytes_in += len(data)
        self.buf += data
        out = []
        buf = self.buf
        while True:
            i = buf.find(SYNC)
            if i < 0:
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                self.garbage_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                break
            if i:
                self.garbage_bytes += i
                del buf[:i]
            if len(buf) < 4:
                break
            ftype, n = buf[2], buf[3]
            if PAYLOAD_LEN.get(ftype) != n:
                self.garbage_bytes += 1
                del buf[:1]
                continue
            need = OVERHEAD + n
            if len(buf) < need:
                break
            body = bytes(buf[2:HEADER + n])
            if crc16(body) != struct.unpack_from("<H", buf, HEADER + n)[0]:
                self.crc_errors += 1
                self.garbage_bytes += 1
                del buf[:1]
                continue
            seq, t_us = struct.unpack_from("<HI", body, 2)
            payload = body[8:]
            del buf[:need]
            self._count_seq(seq, ftype)
            self.frames += 1
            out.append(Frame(ftype, seq, t_us, payload, _decode_fields(ftype, payload)))
        return out

    def _count_seq(self, seq: int, ftype: int) -> None:
        if ftype == HELLO:  # the board (re)started: sequence begins again
            if self._last_seq is not None:
                self.resets += 1
            self._last_seq = seq
            return
        if self._last_seq is not None:
            gap = (seq - self._last_seq - 1) & 0xFFFF
            if gap < 0x8000:
                self.dropped += gap
        self._last_seq = seq

    def stats(self) -> dict:
        return {"frames": self.frames, "dropped": self.dropped, "corrupted": self.crc_errors,
                "garbage_bytes": self.garbage_bytes, "resets": self.resets, "bytes": self.bytes_in}


# the firmware's datasheet scale factors (sen10724.h), used until a HELLO says otherwise
DEFAULT_SCALE = {"acc_lsb": 0.0039 * 9.80665, "gyr_lsb": math.pi / 180.0 / 14.375,
                 "mag_lsb": 100.0 / 1090.0}


class SampleConverter:
    """Counts -> SI rows, with the scale factors of the HELLO and the magnetometer
    calibration of the CONFIG_ACK (the board applies the same before its filter).
    Also unwraps the 32-bit microsecond clock."""

    def __init__(self):
        self.scale = dict(DEFAULT_SCALE)
        self.mag_offset = np.zeros(3)
        self.mag_soft = np.eye(3)
        self.config = None
        self.hello = None
        self._wraps = 0
        self._last_t = None
        self._base = 0.0
        self._last_abs = None

    def update(self, fr: Frame) -> None:
        if fr.type == HELLO:
            self.hello = fr.fields
            self.scale = {k: fr.fields[k] for k in DEFAULT_SCALE}
            if self._last_abs is not None:  # reset: continue after the last sample
                self._base = self._last_abs - fr.t_us * 1e-6
            self._wraps, self._last_t = 0, None
        elif fr.type == CONFIG_ACK:
            self.config = fr.fields
            self.mag_offset = np.asarray(fr.fields["mag_offset"], float)
            self.mag_soft = np.asarray(fr.fields["mag_soft"], float).reshape(3, 3)

    def time(self, t_us: int) -> float:
        if self._last_t is not None and t_us < self._last_t and self._last_t - t_us > 2**31:
            self._wraps += 1
        self._last_t = t_us
        t = self._base + (t_us + self._wraps * 2**32) * 1e-6
        self._last_abs = t
        return t

    def row(self, fr: Frame) -> dict | None:
        """A data row (t, gyr, acc, mag in SI; q if EST), or None for other frames."""
        if fr.type not in (RAW, EST):
            self.update(fr)
            return None
        c = np.asarray(fr.fields["counts"], float)
        st = fr.fields["status"]
        acc = c[0:3] * self.scale["acc_lsb"]
        gyr = c[3:6] * self.scale["gyr_lsb"]
        mag = self.mag_soft @ (c[6:9] * self.scale["mag_lsb"] - self.mag_offset)
        if st & ST_ACC_ERR:
            acc[:] = np.nan
        if st & ST_GYR_ERR:
            gyr[:] = np.nan
        if st & (ST_MAG_ERR | ST_MAG_OVF):
            mag[:] = np.nan
        r = {"t": self.time(fr.t_us), "gyr": gyr, "acc": acc, "mag": mag, "seq": fr.seq,
             "status": st, "missed": fr.fields["missed"]}
        if fr.type == EST:
            r.update(q=np.asarray(fr.fields["q"], float), flags=fr.fields["flags"],
                     mode=fr.fields["mode"], busy_us=fr.fields["busy_us"])
        return r


class LogWriter:
    """Rows of RAW/EST frames to a CSV readable by `strapdown estimate`/`allan`:
    t, gyr_*, acc_*, mag_* (SI), then the on-board quaternion as <mode>_q_w..z,
    then seq, status, flags, missed, busy_us. Each row is flushed as written, so a
    recorder killed mid-run leaves a valid file. The header is written with the
    first data row (the mode is known by then)."""

    META = ["seq", "status", "flags", "missed", "busy_us"]

    def __init__(self, fh, t_offset: float = 0.0):
        self.fh = fh
        self.t_offset = t_offset
        self.mode = None
        self.rows = 0
        self._header = False

    def write(self, r: dict) -> None:
        if not self._header:
            self.mode = r.get("mode") if "q" in r else None
            cols = ["t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z", "mag_x", "mag_y", "mag_z"]
            if self.mode:
                cols += [f"{self.mode}_q_{c}" for c in "wxyz"]
            self.fh.write(",".join(cols + self.META) + "\n")
            self._header = True
        vals = [r["t"] + self.t_offset, *r["gyr"], *r["acc"], *r["mag"]]
        if self.mode:
            q = r.get("q") if r.get("mode") == self.mode else None
            vals += list(q) if q is not None else [math.nan] * 4
        text = ",".join(f"{v:.9g}" for v in vals)
        meta = [r["seq"], r["status"], r.get("flags", 0), r["missed"], r.get("busy_us", 0)]
        self.fh.write(text + "," + ",".join(str(int(v)) for v in meta) + "\n")
        self.fh.flush()
        self.rows += 1
