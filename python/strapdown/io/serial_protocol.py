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

from ..errors import InputError

SYNC = b"\xa5\x5a"
HEADER = 10
OVERHEAD = 12
PROTO_VERSION = 3

HELLO, CONFIG, CONFIG_ACK, CALIB, CALIB_ACK, CMD = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
RAW, EST, STATUS = 0x10, 0x11, 0x12
CAL_BYTES = 144          # the calibration record: 36 float32
CAL_CHUNKS = 6           # STATUS frames that carry it all
CAL_CHUNK = CAL_BYTES // CAL_CHUNKS  # bytes of it per STATUS frame
PAYLOAD_LEN = {HELLO: 24, CONFIG: 54, CONFIG_ACK: 56, CALIB: 2 + CAL_BYTES,
               CALIB_ACK: 4 + CAL_BYTES, CMD: 2, RAW: 30, EST: 50, STATUS: 21 + CAL_CHUNK}
TYPE_NAMES = {HELLO: "hello", CONFIG: "config", CONFIG_ACK: "config_ack", CALIB: "calib",
              CALIB_ACK: "calib_ack", CMD: "cmd", RAW: "raw", EST: "est", STATUS: "status"}

# protocol mode ids; the firmware's table (examples/strapdown_imu/modes.c) maps them
MODES = {"raw": 0, "ekf": 1, "ekf_rw": 2, "mekf": 3}
MODE_NAMES = {v: k for k, v in MODES.items()}
CONFIG_SOURCES = {0: "default", 1: "frame", 2: "eeprom"}
CAL_SOURCES = {0: "default", 1: "eeprom", 2: "host"}
GYR_CAL = {0: "zero", 1: "stored", 2: "startup", 3: "rest"}
_CODE_CAL = {v: k for k, v in CAL_SOURCES.items()}
_CODE_GYR = {v: k for k, v in GYR_CAL.items()}
RESULTS = {0: "ok", 1: "no frame", 2: "bad field", 3: "rate the timer cannot make",
           4: "singular matrix", 5: "mode not in this image"}
CMD_CALIB, CMD_WDT_TEST = 1, 2
RESET_BITS = {0x01: "power-on", 0x02: "external", 0x04: "brown-out", 0x08: "watchdog"}
RST_WATCHDOG = 0x08
LATE_US = 200  # SD_LATE_US: a sample started later than this after its tick is missed
F_CPU = 16_000_000

# status bits of RAW/EST frames
ST_ACC_ERR, ST_GYR_ERR, ST_MAG_ERR, ST_MAG_OVF, ST_BUS_RECOVERED = 0x01, 0x02, 0x04, 0x08, 0x10

_CFG_FLOATS = [("mag_ref", 3), ("gyr_noise", 3), ("bias_rw", 3), ("meas_var", 1), ("p0", 1),
               ("p0_bias", 1)]
# the calibration record, in order (SI: rad/s, m/s^2, uT); matrices row-major
CAL_FIELDS = [("gyr_offset", 3), ("acc_offset", 3), ("acc_matrix", 9), ("mag_offset", 3),
              ("mag_matrix", 9), ("gyr_matrix", 9)]
# keys of a configuration dict that belong to the calibration (CALIB frame);
# mag_soft is the magnetometer matrix's older name
_CAL_ALIASES = {"mag_soft": "mag_matrix"}


def rate_ok(rate_hz: int, f_cpu: int = F_CPU) -> bool:
    """sd_proto_rate_ok: 4..500 Hz and Timer1 (prescaler 8, or 64 when the top
    overflows 16 bits) makes it to within 100 ppm."""
    r = int(rate_hz)
    if r != rate_hz or not 4 <= r <= 500:
        return False
    f = f_cpu // 8
    if (f + r // 2) // r > 65536:
        f = f_cpu // 64
    top = (f + r // 2) // r
    return 2 <= top <= 65536 and abs(top * r - f) * 10000 <= top * r


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(bytes(data), 0xFFFF)


def encode_frame(ftype: int, seq: int, t_us: int, payload: bytes) -> bytes:
    body = struct.pack("<BBHI", ftype, len(payload), seq & 0xFFFF, t_us & 0xFFFFFFFF) + bytes(payload)
    return SYNC + body + struct.pack("<H", crc16(body))


def default_config() -> dict:
    """The firmware's defaults (sd_proto_config_defaults); filter parameters 0 = on-board default."""
    return {"mode": "mekf", "triad_method": 0, "rate_hz": 50, "save": 0, "frame": 0,
            "mag_ref": [20.0, 0.0, 45.0], "gyr_noise": [0.0, 0.0, 0.0],
            "bias_rw": [0.0, 0.0, 0.0], "meas_var": 0.0, "p0": 0.0, "p0_bias": 0.0}


DEFAULT_MAG_REF = (20.0, 0.0, 45.0)


def default_calib() -> dict:
    """sd_proto_calib_defaults: zero offsets, identity matrices (an uncalibrated board)."""
    eye = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    return {"gyr_offset": [0.0] * 3, "acc_offset": [0.0] * 3, "acc_matrix": list(eye),
            "mag_offset": [0.0] * 3, "mag_matrix": list(eye), "gyr_matrix": list(eye)}


def pack_calib(cal: dict) -> bytes:
    """The 144-byte record; ValueError for a wrong size, a non-finite value or a matrix
    the board would refuse (|det| outside 0.1..10, sd_proto_calib_unpack)."""
    c = default_calib()
    for k, v in cal.items():
        c[_CAL_ALIASES.get(k, k)] = v
    out = b""
    for name, n in CAL_FIELDS:
        v = np.atleast_1d(np.asarray(c[name], float)).ravel()
        if v.size != n:
            raise InputError(f"calibration {name} needs {n} values")
        if not np.all(np.isfinite(v)):
            raise InputError(f"calibration {name} must be finite numbers")
        if n == 9 and not 0.1 <= abs(np.linalg.det(v.reshape(3, 3))) <= 10.0:
            raise InputError(f"calibration {name} is singular or not a calibration "
                             f"(|det| {abs(np.linalg.det(v.reshape(3, 3))):.3g} outside 0.1..10)")
        out += struct.pack(f"<{n}f", *v)
    return out


def unpack_calib(p: bytes) -> dict:
    c, off = {}, 0
    for name, n in CAL_FIELDS:
        c[name] = list(struct.unpack_from(f"<{n}f", p, off))
        off += 4 * n
    return c


def calib_hash(cal) -> int:
    """CRC-16 of the packed record (bytes or dict): the hash the board reports."""
    return crc16(cal if isinstance(cal, (bytes, bytearray)) else pack_calib(cal))


def calib_frame(cal: dict, save: bool = False, seq: int = 0) -> bytes:
    return encode_frame(CALIB, seq, 0, bytes([1 if save else 0, 0]) + pack_calib(cal))


def cmd_frame(cmd: int, arg: int = 0, seq: int = 0) -> bytes:
    return encode_frame(CMD, seq, 0, bytes([cmd, arg]))


def split_config(cfg: dict) -> tuple[dict, dict | None]:
    """(configuration, calibration or None): calibration keys go to the CALIB frame."""
    cal_keys = {n for n, _ in CAL_FIELDS} | set(_CAL_ALIASES)
    cal = {k: v for k, v in cfg.items() if k in cal_keys}
    return {k: v for k, v in cfg.items() if k not in cal_keys}, (cal or None)


def pack_config(cfg: dict) -> bytes:
    c = default_config()
    c.update(split_config(cfg)[0])
    unknown = set(c) - set(default_config())
    if unknown:
        raise InputError(f"unknown configuration key(s): {', '.join(sorted(unknown))}")
    if not rate_ok(c["rate_hz"]):
        raise InputError(f"rate {c['rate_hz']} Hz: the board's timer cannot make it (4..500 Hz, "
                         f"within 100 ppm)")
    mode = MODES[c["mode"]] if isinstance(c["mode"], str) else int(c["mode"])
    out = struct.pack("<BBHBB", mode, int(c["triad_method"]), int(c["rate_hz"]), int(c["save"]),
                      int(c["frame"]))
    for name, n in _CFG_FLOATS:
        v = np.atleast_1d(np.asarray(c[name], float)).ravel()
        if v.size != n:
            raise InputError(f"config {name} needs {n} values")
        if not np.all(np.isfinite(v)):  # the board would take NaN into its filter state
            raise InputError(f"config {name} must be finite numbers")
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
    """The bytes the PC sends after the board's HELLO: a CALIB frame first when cfg holds
    calibration keys (mag_offset, mag_matrix/mag_soft, acc_*, gyr_offset, gyr_matrix; a whole record:
    the parts not given are the identity; saved when cfg's save is set), then the CONFIG
    frame that ends the board's start-up wait."""
    conf, cal = split_config(cfg)
    out = b""
    if cal is not None:
        out += calib_frame(cal, save=bool(int(cfg.get("save", 0)) & 1), seq=seq)
    return out + encode_frame(CONFIG, seq, 0, pack_config(conf))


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
        proto, fw, chips, modes, f_cpu, a, g, m, rst, _, wdt = struct.unpack("<BBBBIfffBBH", p)
        return {"proto": proto, "fw": fw, "chips": chips, "modes": modes, "f_cpu": f_cpu,
                "acc_lsb": a, "gyr_lsb": g, "mag_lsb": m, "reset": rst,
                "reset_cause": reset_names(rst), "wdt_resets": wdt}
    if ftype == CONFIG:
        return unpack_config(p)
    if ftype == CONFIG_ACK:
        d = unpack_config(p[2:])
        d["source"] = CONFIG_SOURCES.get(p[0], p[0])
        d["result"] = RESULTS.get(p[1], p[1])
        return d
    if ftype == CALIB:
        return {"save": p[0] & 1, **unpack_calib(p[2:]), "hash": crc16(p[2:])}
    if ftype == CALIB_ACK:
        res, src, h = struct.unpack_from("<BBH", p, 0)
        return {"result": RESULTS.get(res, res), "source": CAL_SOURCES.get(src, src), "hash": h,
                "record": bytes(p[4:]), **unpack_calib(p[4:])}
    if ftype == CMD:
        return {"cmd": p[0], "arg": p[1]}
    if ftype == STATUS:
        v = struct.unpack_from("<BBHBBHHHHHHHB", p, 0)
        keys = ["cfg_src", "cal_src", "cal_hash", "gyr_cal", "reset", "wdt_resets", "late",
                "skipped", "rx_crc", "rx_bad", "i2c_err", "bus_recoveries", "chunk"]
        d = dict(zip(keys, v))
        d["cfg_src"] = CONFIG_SOURCES.get(d["cfg_src"], d["cfg_src"])
        d["cal_src"] = CAL_SOURCES.get(d["cal_src"], d["cal_src"])
        d["gyr_cal"] = GYR_CAL.get(d["gyr_cal"], d["gyr_cal"])
        d["data"] = bytes(p[21:])
        return d
    if ftype == RAW:
        status, missed = struct.unpack_from("<BH", p, 0)
        d = {"status": status, "missed": missed, "counts": struct.unpack_from("<9h", p, 3)}
        d.update(_cal_state(p, 21))
        return d
    if ftype == EST:
        status, flags, mode, missed, busy = struct.unpack_from("<BBBHH", p, 0)
        d = {"status": status, "flags": flags, "mode": MODE_NAMES.get(mode, mode),
             "missed": missed, "busy_us": busy, "counts": struct.unpack_from("<9h", p, 7),
             "q": struct.unpack_from("<4f", p, 25)}
        d.update(_cal_state(p, 41))
        return d
    return {}


def _cal_state(p: bytes, off: int) -> dict:
    cal, h, g0, g1, g2 = struct.unpack_from("<BH3h", p, off)
    return {"cal_src": CAL_SOURCES.get(cal & 3, cal & 3), "gyr_cal": GYR_CAL[(cal >> 2) & 3],
            "cal_hash": h, "gyr_off16": (g0, g1, g2)}


def reset_names(bits: int) -> str:
    """'watchdog', 'power-on+external', ... or 'unknown' (a bootloader cleared MCUSR)."""
    names = [n for b, n in RESET_BITS.items() if bits & b]
    return "+".join(names) if names else "unknown"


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
def _chip_lsb() -> dict:
    from ..sensors.sensor_models import ADXL345_LSB, HMC5883L_LSB, ITG3200_LSB
    return {"acc_lsb": ADXL345_LSB, "gyr_lsb": ITG3200_LSB, "mag_lsb": HMC5883L_LSB}


DEFAULT_SCALE = _chip_lsb()


class SampleConverter:
    """Counts -> SI rows, with the scale factors of the HELLO and the calibration each
    frame names by its hash (the board applies the same before its filter):
    gyr = G (16 counts - gyr_off16) lsb / 16, acc = A (counts lsb - b), mag = M (counts lsb - h).
    Calibrations are learned from CALIB_ACK frames and from the record the STATUS frames
    carry in CAL_CHUNKS chunks, so a converter that starts mid-stream or lost the ACK learns
    it within CAL_CHUNKS STATUS frames. Rows whose calibration is not known (yet) have
    cal_known False and NaN gyr/acc/mag; gyr_raw/acc_raw/mag_raw are always there (and
    gyr_offset_only, the rate with the offsets removed but before G). Also unwraps the
    32-bit microsecond clock."""

    def __init__(self):
        self.scale = dict(DEFAULT_SCALE)
        d = pack_calib(default_calib())
        self.cals = {crc16(d): unpack_calib(d)}  # hash -> calibration dict
        self.calib = None      # the last CALIB_ACK's fields
        self.status = None     # the last STATUS's fields
        self.config = None
        self.hello = None
        self.wdt_resets = 0    # watchdog resets seen (HELLO reset cause)
        self._chunks: dict[int, list] = {}
        self._wraps = 0
        self._last_t = None
        self._base = 0.0
        self._last_abs = None

    def _learn(self, h: int, record: bytes) -> None:
        if crc16(record) == h and h not in self.cals:
            self.cals[h] = unpack_calib(record)

    def update(self, fr: Frame) -> None:
        if fr.type == HELLO:
            self.hello = fr.fields
            self.scale = {k: fr.fields[k] for k in DEFAULT_SCALE}
            if fr.fields["reset"] & RST_WATCHDOG:
                self.wdt_resets += 1
            if self._last_abs is not None:  # reset: continue after the last sample
                self._base = self._last_abs - fr.t_us * 1e-6
            self._wraps, self._last_t = 0, None
        elif fr.type == CONFIG_ACK:
            self.config = fr.fields
        elif fr.type == CALIB_ACK:
            self.calib = fr.fields
            self._learn(fr.fields["hash"], fr.fields["record"])
        elif fr.type == STATUS:
            self.status = fr.fields
            h, k = fr.fields["cal_hash"], fr.fields["chunk"]
            if h not in self.cals and 0 <= k < CAL_CHUNKS:
                parts = self._chunks.setdefault(h, [None] * CAL_CHUNKS)
                parts[k] = fr.fields["data"]
                if all(x is not None for x in parts):
                    self._learn(h, b"".join(parts))
                    if h not in self.cals:  # a chunk was stale: start again
                        self._chunks[h] = [None] * CAL_CHUNKS

    def time(self, t_us: int) -> float:
        if self._last_t is not None and t_us < self._last_t and self._last_t - t_us > 2**31:
            self._wraps += 1
        self._last_t = t_us
        t = self._base + (t_us + self._wraps * 2**32) * 1e-6
        self._last_abs = t
        return t

    def calibrate(self, r: dict) -> bool:
        """Fills r's gyr/acc/mag from gyr_offset_only/acc_raw/mag_raw with the calibration of
        r's hash; False (NaN values) while that calibration is unknown."""
        cal = self.cals.get(r["cal_hash"])
        if cal is None:
            r["gyr"], r["acc"], r["mag"] = np.full(3, np.nan), np.full(3, np.nan), np.full(3, np.nan)
            r["cal_known"] = False
            return False
        r["gyr"] = np.reshape(cal["gyr_matrix"], (3, 3)) @ r["gyr_offset_only"]
        A = np.reshape(cal["acc_matrix"], (3, 3))
        M = np.reshape(cal["mag_matrix"], (3, 3))
        r["acc"] = A @ (r["acc_raw"] - np.asarray(cal["acc_offset"]))
        r["mag"] = M @ (r["mag_raw"] - np.asarray(cal["mag_offset"]))
        r["cal_known"] = True
        return True

    def row(self, fr: Frame) -> dict | None:
        """A data row (t, gyr, acc, mag in SI; q if EST), or None for other frames."""
        if fr.type not in (RAW, EST):
            self.update(fr)
            return None
        f = fr.fields
        c = np.asarray(f["counts"], float)
        st = f["status"]
        acc = c[0:3] * self.scale["acc_lsb"]
        gyr_raw = c[3:6] * self.scale["gyr_lsb"]
        gyr = (16.0 * c[3:6] - np.asarray(f["gyr_off16"], float)) * (self.scale["gyr_lsb"] / 16.0)
        mag = c[6:9] * self.scale["mag_lsb"]
        if st & ST_ACC_ERR:
            acc[:] = np.nan
        if st & ST_GYR_ERR:
            gyr[:] = gyr_raw[:] = np.nan
        if st & (ST_MAG_ERR | ST_MAG_OVF):
            mag[:] = np.nan
        r = {"t": self.time(fr.t_us), "gyr_offset_only": gyr, "gyr_raw": gyr_raw, "acc_raw": acc, "mag_raw": mag,
             "seq": fr.seq,
             "status": st, "missed": f["missed"], "cal_src": f["cal_src"], "cal_hash": f["cal_hash"],
             "gyr_cal": f["gyr_cal"], "gyr_off16": f["gyr_off16"]}
        self.calibrate(r)
        if fr.type == EST:
            r.update(q=np.asarray(f["q"], float), flags=f["flags"], mode=f["mode"],
                     busy_us=f["busy_us"])
        return r


BOARD_AXES = "x forward, y right, z down: the SEN-10724 body frame (docs/firmware.md)"


class LogWriter:
    """Rows of RAW/EST frames to a CSV readable by `strapdown estimate`/`allan`:
    t, gyr_*, acc_*, mag_* (SI, calibrated as the board's filter saw them; NaN where
    the row's calibration is unknown), then the on-board quaternion as <mode>_q_w..z,
    then seq, status, flags, missed, busy_us, the calibration state cal_src, cal_hash
    and gyr_cal as numbers (CAL_SOURCES / GYR_CAL codes, the hash as an integer: the
    file stays all-numeric), and gyr_raw_*, acc_raw_*, mag_raw_* (SI, uncalibrated:
    counts x scale, never lost).
    Each row is flushed as written, so a recorder killed mid-run leaves a valid file.
    The header is written with the first data row (the mode is known by then)."""

    META = ["seq", "status", "flags", "missed", "busy_us"]
    CAL = ["cal_src", "cal_hash", "gyr_cal"]
    RAW = ["gyr_raw_x", "gyr_raw_y", "gyr_raw_z", "acc_raw_x", "acc_raw_y", "acc_raw_z",
           "mag_raw_x", "mag_raw_y", "mag_raw_z"]

    def __init__(self, fh, t_offset: float = 0.0, conv: "SampleConverter | None" = None):
        self.fh = fh
        self.t_offset = t_offset
        self.conv = conv  # what the board said about itself, for the header lines
        self.mode = None
        self.rows = 0
        self._header = False

    def header(self) -> str:
        """The io/header.py lines from the board's CONFIG_ACK (frame, field, rate); units
        and axes are the recorder's own (SI, the SEN-10724 body frame)."""
        from .header import header_lines
        cfg = self.conv.config if self.conv is not None else None
        if not cfg:
            return header_lines(axes=BOARD_AXES)
        frame = "enu" if cfg.get("frame") == 1 else "ned"
        m = [float(v) for v in cfg.get("mag_ref", ())]
        ned = None if len(m) != 3 else (m if frame == "ned" else [m[1], m[0], -m[2]])
        return header_lines(frame=frame, mag_ref_ned=ned, rate=cfg.get("rate_hz"),
                            field=f"the board's configuration ({cfg.get('source', '?')})",
                            axes=BOARD_AXES)

    def write(self, r: dict) -> None:
        if not self._header:
            self.mode = r.get("mode") if "q" in r else None
            cols = ["t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z", "mag_x", "mag_y", "mag_z"]
            if self.mode:
                cols += [f"{self.mode}_q_{c}" for c in "wxyz"]
            self.fh.write(self.header() + ",".join(cols + self.META + self.CAL + self.RAW) + "\n")
            self._header = True
        vals = [r["t"] + self.t_offset, *r["gyr"], *r["acc"], *r["mag"]]
        if self.mode:
            q = r.get("q") if r.get("mode") == self.mode else None
            vals += list(q) if q is not None else [math.nan] * 4
        text = ",".join(f"{v:.9g}" for v in vals)
        meta = [r["seq"], r["status"], r.get("flags", 0), r["missed"], r.get("busy_us", 0)]
        cal = [str(_CODE_CAL.get(r.get("cal_src"), -1)), str(r.get("cal_hash", -1)),
               str(_CODE_GYR.get(r.get("gyr_cal"), -1))]
        raw = [*r.get("gyr_raw", r["gyr"]), *r.get("acc_raw", r["acc"]), *r.get("mag_raw", r["mag"])]
        self.fh.write(text + "," + ",".join(str(int(v)) for v in meta) + "," + ",".join(cal) + ","
                      + ",".join(f"{v:.9g}" for v in raw) + "\n")
        self.fh.flush()
        self.rows += 1
