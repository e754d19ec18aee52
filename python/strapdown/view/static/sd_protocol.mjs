// The board's binary protocol, decoding side, for the page's direct Web Serial link
// (docs/protocol.md; the reference is python/strapdown/io/serial_protocol.py, which
// tests/python/test_view_decoder.py checks this against byte for byte).
// Frame: A5 5A | type u8 | len u8 | seq u16 | t_us u32 | payload | crc16 (CCITT-FALSE
// over type..payload), little-endian. On any failure one byte is dropped and the hunt
// for the next A5 5A goes on; nothing throws on input.

export const HELLO = 0x01, CONFIG = 0x02, CONFIG_ACK = 0x03, CALIB = 0x04, CALIB_ACK = 0x05,
  CMD = 0x06, RAW = 0x10, EST = 0x11, STATUS = 0x12;
export const PAYLOAD_LEN = { [HELLO]: 24, [CONFIG]: 54, [CONFIG_ACK]: 56, [CALIB]: 146,
  [CALIB_ACK]: 148, [CMD]: 2, [RAW]: 30, [EST]: 50, [STATUS]: 45 };
export const MODE_NAMES = { 0: 'raw', 1: 'ekf', 2: 'ekf_rw', 3: 'mekf' };
const HEADER = 10, OVERHEAD = 12;

export function crc16(bytes, start = 0, end = bytes.length) {
  let c = 0xffff;
  for (let i = start; i < end; i++) {
    c ^= bytes[i] << 8;
    for (let k = 0; k < 8; k++) c = c & 0x8000 ? ((c << 1) ^ 0x1021) & 0xffff : (c << 1) & 0xffff;
  }
  return c;
}

// the calibration record (36 float32, SI, matrices row-major), as unpack_calib
const CAL_FIELDS = [['gyr_offset', 3], ['acc_offset', 3], ['acc_matrix', 9], ['mag_offset', 3],
  ['mag_matrix', 9], ['gyr_matrix', 9]];
export function unpackCalib(rec) {
  const v = new DataView(rec.buffer, rec.byteOffset, rec.byteLength), c = {};
  let o = 0;
  for (const [name, n] of CAL_FIELDS) {
    c[name] = Array.from({ length: n }, (_, k) => v.getFloat32(o + 4 * k, true));
    o += 4 * n;
  }
  return c;
}
const hex = (b) => Array.from(b, (x) => x.toString(16).padStart(2, '0')).join('');

function fields(type, p) {
  const v = new DataView(p.buffer, p.byteOffset, p.byteLength);
  const i16 = (o, n) => Array.from({ length: n }, (_, k) => v.getInt16(o + 2 * k, true));
  const f32 = (o, n) => Array.from({ length: n }, (_, k) => v.getFloat32(o + 4 * k, true));
  // RAW/EST: the calibration the sample was taken with (codes: cal_src bits 0-1, gyr_cal 2-3)
  const calState = (o) => ({ cal_src: p[o] & 3, gyr_cal: (p[o] >> 2) & 3, cal_hash: v.getUint16(o + 1, true),
    gyr_off16: i16(o + 3, 3) });
  if (type === EST) {
    return { status: p[0], flags: p[1], mode: MODE_NAMES[p[2]] ?? p[2], missed: v.getUint16(3, true),
      busy_us: v.getUint16(5, true), counts: i16(7, 9), q: f32(25, 4), ...calState(41) };
  }
  if (type === RAW) return { status: p[0], missed: v.getUint16(1, true), counts: i16(3, 9), ...calState(21) };
  if (type === HELLO) {
    return { proto: p[0], fw: p[1], chips: p[2], modes: p[3], f_cpu: v.getUint32(4, true),
      acc_lsb: v.getFloat32(8, true), gyr_lsb: v.getFloat32(12, true), mag_lsb: v.getFloat32(16, true),
      reset: p[20], wdt_resets: v.getUint16(22, true) };
  }
  if (type === CONFIG_ACK) {
    return { source: p[0], result: p[1], mode: MODE_NAMES[p[2]] ?? p[2], rate_hz: v.getUint16(4, true),
      frame: p[7], mag_ref: f32(8, 3) };
  }
  if (type === CALIB_ACK) {
    const record = p.slice(4);
    return { result: p[0], source: p[1], hash: v.getUint16(2, true), record: hex(record), ...unpackCalib(record) };
  }
  if (type === STATUS) {
    return { cfg_src: p[0], cal_src: p[1], cal_hash: v.getUint16(2, true), gyr_cal: p[4], reset: p[5],
      wdt_resets: v.getUint16(6, true), late: v.getUint16(8, true), skipped: v.getUint16(10, true),
      rx_crc: v.getUint16(12, true), rx_bad: v.getUint16(14, true), i2c_err: v.getUint16(16, true),
      bus_recoveries: v.getUint16(18, true), chunk: p[20], data: hex(p.subarray(21)) };
  }
  return {};
}

export class Decoder {
  constructor() {
    this.buf = new Uint8Array(0);
    this.frames = 0; this.crc_errors = 0; this.garbage_bytes = 0; this.dropped = 0;
    this.resets = 0; this.bytes_in = 0; this.lastSeq = null;
  }

  feed(data) {
    this.bytes_in += data.length;
    const b = new Uint8Array(this.buf.length + data.length);
    b.set(this.buf); b.set(data, this.buf.length);
    let s = 0;
    const out = [];
    for (;;) {
      let i = s;
      while (i + 1 < b.length && !(b[i] === 0xa5 && b[i + 1] === 0x5a)) i++;
      if (i + 1 >= b.length) {                 // no sync: keep a trailing A5
        const keep = b.length > s && b[b.length - 1] === 0xa5 ? 1 : 0;
        this.garbage_bytes += b.length - s - keep;
        s = b.length - keep;
        break;
      }
      this.garbage_bytes += i - s;
      s = i;
      if (b.length - s < 4) break;
      const type = b[s + 2], n = b[s + 3];
      if (PAYLOAD_LEN[type] !== n) { this.garbage_bytes++; s++; continue; }
      if (b.length - s < OVERHEAD + n) break;
      const crc = b[s + HEADER + n] | (b[s + HEADER + n + 1] << 8);
      if (crc16(b, s + 2, s + HEADER + n) !== crc) { this.crc_errors++; this.garbage_bytes++; s++; continue; }
      const seq = b[s + 4] | (b[s + 5] << 8);
      const t_us = (b[s + 6] | (b[s + 7] << 8) | (b[s + 8] << 16) | (b[s + 9] << 24)) >>> 0;
      const payload = b.slice(s + HEADER, s + HEADER + n);
      s += OVERHEAD + n;
      this.countSeq(seq, type);
      this.frames++;
      out.push({ type, seq, t_us, payload, fields: fields(type, payload) });
    }
    this.buf = b.slice(s);
    return out;
  }

  countSeq(seq, type) {
    if (type === HELLO) {
      if (this.lastSeq !== null) this.resets++;
      this.lastSeq = seq;
      return;
    }
    if (this.lastSeq !== null) {
      const gap = (seq - this.lastSeq - 1) & 0xffff;
      if (gap < 0x8000) this.dropped += gap;
    }
    this.lastSeq = seq;
  }

  stats() {
    return { frames: this.frames, dropped: this.dropped, corrupted: this.crc_errors,
      garbage_bytes: this.garbage_bytes, resets: this.resets, bytes: this.bytes_in };
  }
}

// ---- counts -> SI, as strapdown.io.serial_protocol.SampleConverter ---------------------
// the firmware's datasheet scale factors (sen10724.h), used until a HELLO says otherwise
export const DEFAULT_SCALE = { acc_lsb: 0.0039 * 9.80665, gyr_lsb: Math.PI / 180.0 / 14.375,
  mag_lsb: 100.0 / 1090.0 };
export const DEFAULT_MAG_REF = [20.0, 0.0, 45.0];   // sd_proto_config_defaults
export const ST_ACC_ERR = 0x01, ST_GYR_ERR = 0x02, ST_MAG_ERR = 0x04, ST_MAG_OVF = 0x08;
const CAL_BYTES = 144, CAL_CHUNKS = 6, CAL_CHUNK = CAL_BYTES / CAL_CHUNKS;

const fromHex = (h) => Uint8Array.from(h.match(/../g) || [], (x) => parseInt(x, 16));
function defaultRecord() {   // sd_proto_calib_defaults: zero offsets, identity matrices
  const b = new Uint8Array(CAL_BYTES), v = new DataView(b.buffer);
  for (const o of [6, 10, 14, 18, 22, 26, 27, 31, 35]) v.setFloat32(4 * o, 1.0, true);  // the diagonals
  return b;
}
const mat3 = (M, x) => [0, 1, 2].map((i) => M[3 * i] * x[0] + M[3 * i + 1] * x[1] + M[3 * i + 2] * x[2]);

// RAW/EST frames -> SI rows, with the HELLO's scale factors and the calibration each frame
// names by its hash (learned from CALIB_ACK frames and from the record the STATUS frames carry
// in CAL_CHUNKS chunks): gyr = G (16 counts - gyr_off16) lsb / 16, acc = A (counts lsb - b),
// mag = M (counts lsb - h); NaN where the status flags a sensor error or the calibration is not
// known (yet). Float64 arithmetic in the same order as the Python converter's numpy.
export class SampleConverter {
  constructor() {
    this.scale = { ...DEFAULT_SCALE };
    const d = defaultRecord();
    this.cals = new Map([[crc16(d), unpackCalib(d)]]);
    this.config = null; this.chunks = new Map();
    this.wraps = 0; this.lastT = null; this.base = 0; this.lastAbs = null;
  }

  learn(h, rec) {
    if (crc16(rec) === h && !this.cals.has(h)) this.cals.set(h, unpackCalib(rec));
  }

  update(f) {
    const x = f.fields;
    if (f.type === HELLO) {
      this.scale = { acc_lsb: x.acc_lsb, gyr_lsb: x.gyr_lsb, mag_lsb: x.mag_lsb };
      if (this.lastAbs !== null) this.base = this.lastAbs - f.t_us * 1e-6;  // reset: go on after it
      this.wraps = 0; this.lastT = null;
    } else if (f.type === CONFIG_ACK) {
      this.config = x;
    } else if (f.type === CALIB_ACK) {
      this.learn(x.hash, fromHex(x.record));
    } else if (f.type === STATUS) {
      const h = x.cal_hash, k = x.chunk;
      if (!this.cals.has(h) && k < CAL_CHUNKS) {
        if (!this.chunks.has(h)) this.chunks.set(h, new Array(CAL_CHUNKS).fill(null));
        const parts = this.chunks.get(h);
        parts[k] = fromHex(x.data);
        if (parts.every((c) => c !== null)) {
          const rec = new Uint8Array(CAL_BYTES);
          parts.forEach((c, i) => rec.set(c, i * CAL_CHUNK));
          this.learn(h, rec);
          if (!this.cals.has(h)) this.chunks.set(h, new Array(CAL_CHUNKS).fill(null));  // a stale chunk
        }
      }
    }
  }

  // the navigation-frame references of the board's configuration (CONFIG_ACK, else the
  // firmware's default): gravity's direction and the field
  ref() {
    const enu = this.config && this.config.frame === 1;
    return { acc: enu ? [0, 0, 1] : [0, 0, -1], mag: this.config ? this.config.mag_ref : [...DEFAULT_MAG_REF] };
  }

  time(t_us) {
    if (this.lastT !== null && t_us < this.lastT && this.lastT - t_us > 2 ** 31) this.wraps++;
    this.lastT = t_us;
    const t = this.base + (t_us + this.wraps * 2 ** 32) * 1e-6;
    this.lastAbs = t;
    return t;
  }

  // a RAW/EST frame -> { t, gyr, acc, mag, cal_known }; other frames update the state (null)
  row(f) {
    if (f.type !== RAW && f.type !== EST) { this.update(f); return null; }
    const x = f.fields, c = x.counts, st = x.status, s = this.scale;
    const nan3 = () => [NaN, NaN, NaN];
    let accRaw = c.slice(0, 3).map((v) => v * s.acc_lsb);
    let gyr = [0, 1, 2].map((i) => (16.0 * c[3 + i] - x.gyr_off16[i]) * (s.gyr_lsb / 16.0));
    let magRaw = c.slice(6, 9).map((v) => v * s.mag_lsb);
    if (st & ST_ACC_ERR) accRaw = nan3();
    if (st & ST_GYR_ERR) gyr = nan3();
    if (st & (ST_MAG_ERR | ST_MAG_OVF)) magRaw = nan3();
    const cal = this.cals.get(x.cal_hash);
    const r = { t: this.time(f.t_us), gyr: nan3(), acc: nan3(), mag: nan3(), cal_known: !!cal };
    if (cal) {
      r.gyr = mat3(cal.gyr_matrix, gyr);
      r.acc = mat3(cal.acc_matrix, accRaw.map((v, i) => v - cal.acc_offset[i]));
      r.mag = mat3(cal.mag_matrix, magRaw.map((v, i) => v - cal.mag_offset[i]));
    }
    return r;
  }
}
