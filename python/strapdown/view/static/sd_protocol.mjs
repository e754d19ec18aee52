// The board's binary protocol, decoding side, for the page's direct Web Serial link
// (docs/protocol.md; the reference is python/strapdown/io/serial_protocol.py, which
// tests/python/test_view_decoder.py checks this against byte for byte).
// Frame: A5 5A | type u8 | len u8 | seq u16 | t_us u32 | payload | crc16 (CCITT-FALSE
// over type..payload), little-endian. On any failure one byte is dropped and the hunt
// for the next A5 5A goes on; nothing throws on input.

export const HELLO = 0x01, CONFIG = 0x02, CONFIG_ACK = 0x03, CALIB = 0x04, CALIB_ACK = 0x05,
  CMD = 0x06, RAW = 0x10, EST = 0x11, STATUS = 0x12;
export const PAYLOAD_LEN = { [HELLO]: 24, [CONFIG]: 54, [CONFIG_ACK]: 56, [CALIB]: 110,
  [CALIB_ACK]: 112, [CMD]: 2, [RAW]: 30, [EST]: 50, [STATUS]: 48 };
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

function fields(type, p) {
  const v = new DataView(p.buffer, p.byteOffset, p.byteLength);
  const i16 = (o, n) => Array.from({ length: n }, (_, k) => v.getInt16(o + 2 * k, true));
  const f32 = (o, n) => Array.from({ length: n }, (_, k) => v.getFloat32(o + 4 * k, true));
  if (type === EST) {
    return { status: p[0], flags: p[1], mode: MODE_NAMES[p[2]] ?? p[2], missed: v.getUint16(3, true),
      busy_us: v.getUint16(5, true), counts: i16(7, 9), q: f32(25, 4) };
  }
  if (type === RAW) return { status: p[0], missed: v.getUint16(1, true), counts: i16(3, 9) };
  if (type === HELLO) {
    return { proto: p[0], fw: p[1], chips: p[2], modes: p[3], f_cpu: v.getUint32(4, true),
      acc_lsb: v.getFloat32(8, true), gyr_lsb: v.getFloat32(12, true), mag_lsb: v.getFloat32(16, true) };
  }
  if (type === CONFIG_ACK) {
    return { source: p[0], result: p[1], mode: MODE_NAMES[p[2]] ?? p[2], rate_hz: v.getUint16(4, true),
      frame: p[7] };
  }
  if (type === STATUS) {
    return { cfg_src: p[0], cal_src: p[1], cal_hash: v.getUint16(2, true), gyr_cal: p[4],
      late: v.getUint16(8, true), rx_crc: v.getUint16(12, true), rx_bad: v.getUint16(14, true) };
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
