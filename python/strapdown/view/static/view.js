// Strapdown view: the board's attitude from the server's WebSocket, drawn once per
// display frame (requestAnimationFrame). Rows: [index, t, w, x, y, z, roll, pitch, yaw,
// flags, sent_ms]; q rotates body -> navigation frame, angles are the C core's ZYX, deg.
// A board in raw mode sends no estimate: its rows carry a 12th item, the sensors [gyr, acc,
// mag] (SI), and the page runs the project's C filter compiled to WebAssembly on them. Over
// direct Web Serial the page makes those rows itself (sd_protocol.mjs's SampleConverter).
import * as THREE from './three.module.js';
import * as proto from './sd_protocol.mjs';
import { load as loadCore, FILTERS } from './sd_core.mjs';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const fixedPose = params.get('pose');   // "w,x,y,z": a fixed pose (reference renders)

// ---- state kept in fixed-size buffers, so the page's memory stays flat ----------
const CHART_S = 30, CAP = 16384;        // 30 s at up to 500 Hz
const ring = { t: new Float64Array(CAP), a: [new Float32Array(CAP), new Float32Array(CAP),
  new Float32Array(CAP)], head: 0, n: 0 };
const LAT_BINS = 5000;                  // latency histogram, 1 ms bins
const latHist = new Uint32Array(LAT_BINS);
const view = window.sdView = {
  received: 0, gaps: 0, lastIndex: null, shown: null, frames: 0, latN: 0, status: {},
  replies: [], paused: false,
  stats() {
    const q = (p) => { let c = 0; const k = p * this.latN;
      for (let i = 0; i < LAT_BINS; i++) { c += latHist[i]; if (c > k) return i + 0.5; } return null; };
    const mem = performance.memory ? performance.memory.usedJSHeapSize : null;
    return { received: this.received, gaps: this.gaps, frames: this.frames, latN: this.latN,
      latMedian: q(0.5), latP99: q(0.99), heap: mem, shown: this.shown };
  },
  resetStats() { latHist.fill(0); this.latN = 0; },
};
let pending = [];                        // rows received since the last display frame

// ---- raw mode: the C core in WebAssembly (static/sd_core.wasm, made by make view-wasm) ----
const est = { core: null, unavailable: null, filter: null, step: null, t0: null, t32: null,
  lastT: null, refKey: null, log: new Float64Array(CAP * 9), logN: 0, raw: false };
try {
  const r = await fetch('static/sd_core.wasm');
  if (!r.ok) throw new Error(`static/sd_core.wasm: HTTP ${r.status}`);
  est.core = await loadCore(await r.arrayBuffer());
} catch (err) {
  est.unavailable = `raw-mode estimation is unavailable: the C core in WebAssembly did not load ` +
    `(${err.message || err}; make view-wasm)`;
}
const wantFilter = params.get('filter');  // ?filter=ekf_rw: another of the core's filters
est.filter = wantFilter && wantFilter in FILTERS && wantFilter !== 'triad' ? wantFilter : 'mekf';
// the last raw-mode estimates [index, w, x, y, z, flags, roll, pitch, yaw (deg)], NaN before
// the filter's start (tests: window.sdView.estimates())
view.estimates = () => { const out = [], n = Math.min(est.logN, CAP);
  for (let j = est.logN - n; j < est.logN; j++) {
    out.push(Array.from(est.log.subarray((j % CAP) * 9, (j % CAP) * 9 + 9), (v) => (Number.isFinite(v) ? v : null)));
  }
  return out; };
view.est = est;

// ---- 3D scene: the SEN-10724 stick and the navigation frame ----------------------
const canvas = $('scene');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setSize(640, 480, false);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xffffff);
const camera = new THREE.PerspectiveCamera(40, 640 / 480, 0.1, 100);
scene.add(new THREE.AmbientLight(0xffffff, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
scene.add(sun);

function label(text, color, size = 0.45) {
  const c = document.createElement('canvas'); c.width = c.height = 64;
  const g = c.getContext('2d');
  g.fillStyle = color; g.font = 'bold 48px sans-serif'; g.textAlign = 'center';
  g.textBaseline = 'middle'; g.fillText(text, 32, 34);
  const s = new THREE.Sprite(new THREE.SpriteMaterial({ map: new THREE.CanvasTexture(c),
    depthTest: false }));
  s.scale.set(size, size, 1);
  return s;
}

function axis(dir, len, color, text, parent, size) {
  const d = new THREE.Vector3(...dir).normalize();
  parent.add(new THREE.ArrowHelper(d, new THREE.Vector3(0, 0, 0), len, color, 0.18, 0.1));
  const l = label(text, '#' + color.toString(16).padStart(6, '0'), size);
  l.position.copy(d.clone().multiplyScalar(len + 0.25));
  parent.add(l);
}

let navFrame = null;
function setFrame(frame) {
  if (navFrame === frame) return;
  navFrame = frame;
  if (scene.userData.nav) scene.remove(scene.userData.nav);
  const g = new THREE.Group();
  const names = frame === 'enu' ? ['E', 'N', 'U'] : ['N', 'E', 'D'];
  const up = frame === 'enu' ? [0, 0, 1] : [0, 0, -1];
  const cols = [0x1565c0, 0x2e7d32, 0x6a1b9a];
  for (let i = 0; i < 3; i++) {
    const d = [0, 0, 0]; d[i] = 1;
    axis(d, 2.6, cols[i], names[i], g, 0.4);
  }
  // a faint ground grid in the horizontal plane
  const grid = new THREE.GridHelper(8, 16, 0xcccccc, 0xe4e4e4);
  grid.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), new THREE.Vector3(...up));
  grid.position.set(...up.map((v) => -1.2 * v));
  g.add(grid);
  scene.add(g);
  scene.userData.nav = g;
  camera.up.set(...up);
  // seen from the south-west, above: north away from the viewer, east to the right
  if (frame === 'enu') camera.position.set(-1.5, -6.5, 3.6); else camera.position.set(-6.5, -1.5, -3.6);
  camera.lookAt(0, 0, 0);
  sun.position.set(...up.map((v, i) => 3 * v + (i === 0 ? -2 : 1)));
  $('frame-label').textContent = frame === 'enu' ? 'navigation frame ENU' : 'navigation frame NED';
}

// the stick, in its body frame (x forward along the stick, y right, z down; component
// side up = -z): 35 x 10 mm board, three chips and the printed axes
const stick = new THREE.Group();
const pcb = new THREE.Mesh(new THREE.BoxGeometry(3.5, 1.0, 0.12),
  new THREE.MeshStandardMaterial({ color: 0xc62828, roughness: 0.7 }));
stick.add(pcb);
for (const [x, w] of [[-1.0, 0.5], [0.0, 0.4], [1.0, 0.35]]) {
  const chip = new THREE.Mesh(new THREE.BoxGeometry(w, w, 0.1),
    new THREE.MeshStandardMaterial({ color: 0x212121 }));
  chip.position.set(x, 0, -0.11);
  stick.add(chip);
}
const header = new THREE.Mesh(new THREE.BoxGeometry(0.25, 0.9, 0.2),
  new THREE.MeshStandardMaterial({ color: 0xffd54f }));
header.position.set(-1.6, 0, -0.14);   // the connector end, at the back (-x)
stick.add(header);
axis([1, 0, 0], 2.3, 0xd32f2f, 'x', stick, 0.45);
axis([0, 1, 0], 1.3, 0x388e3c, 'y', stick, 0.45);
axis([0, 0, 1], 1.3, 0x1976d2, 'z', stick, 0.45);
scene.add(stick);
setFrame('ned');

function setPose(w, x, y, z) {
  if (![w, x, y, z].every(Number.isFinite)) return false;
  stick.quaternion.set(x, y, z, w).normalize();  // three.js order: x, y, z, w
  return true;
}
if (fixedPose) setPose(...fixedPose.split(',').map(Number));

// one raw row: its q, angles and flags from the WASM filter, stepped with float32 time
// relative to the filter's first sample (as strapdown.estimate(..., precision="float32"))
const eulerW = new THREE.Euler(), quatW = new THREE.Quaternion();
function estimateRaw(r) {
  est.raw = true;
  if (!est.core) { showEstimate(); return; }
  const ref = view.status.ref || { acc: navFrame === 'enu' ? [0, 0, 1] : [0, 0, -1], mag: [20, 0, 45] };
  const key = JSON.stringify(ref);
  // a new stream (board reset, restart) or new references: the filter starts again
  if (!est.step || key !== est.refKey || r[1] < est.lastT || r[1] - est.lastT > 1.0) {
    est.step = est.core.stepper(est.filter, ref.acc, ref.mag);
    est.refKey = key; est.t0 = r[1]; est.t32 = null;
    showEstimate();
  }
  est.lastT = r[1];
  if (!est.step) return;
  const s = r[11].map((v) => (v === null ? NaN : v));
  const t32 = Math.fround(r[1] - est.t0);
  const dt = est.t32 === null ? 0 : Math.fround(t32 - est.t32);
  est.t32 = t32;
  const { q, flags } = est.step.step(s.slice(0, 3), s.slice(3, 6), s.slice(6, 9), dt);
  let e = [null, null, null];
  if (q.every(Number.isFinite)) {
    eulerW.setFromQuaternion(quatW.set(q[1], q[2], q[3], q[0]).normalize(), 'ZYX');
    e = [eulerW.x, eulerW.y, eulerW.z].map((v) => v * 180 / Math.PI);
  }
  for (let k = 0; k < 4; k++) r[2 + k] = Number.isFinite(q[k]) ? q[k] : null;
  for (let k = 0; k < 3; k++) r[6 + k] = e[k];
  r[9] = flags;
  est.log.set([r[0], ...q, flags, ...e.map((v) => (v === null ? NaN : v))], (est.logN % CAP) * 9);
  est.logN++;
}
function showEstimate() {
  const el = $('st-estimate'), note = $('wasm-note');
  if (!est.raw) { el.textContent = 'on the board'; note.hidden = true; return; }
  if (!est.core) { el.textContent = 'none (raw)'; note.textContent = est.unavailable; note.hidden = false; return; }
  el.textContent = est.step ? `in the page: ${est.filter} (C core, WebAssembly)` : `refused: ${est.filter}`;
  note.hidden = true;
}
// a row from the server: raw (sensors, no estimate) rows go through the WASM filter first
function takeRow(r) {
  if (r.length > 11 && Array.isArray(r[11])) estimateRaw(r);
  else if (est.raw) { est.raw = false; est.step = null; showEstimate(); }
}

// ---- strip charts ------------------------------------------------------------------
const chart = $('charts'), cg = chart.getContext('2d');
const RANGES = [[-180, 180], [-90, 90], [-180, 180]], NAMES = ['roll', 'pitch', 'yaw'];

function addToRing(r) {
  const i = ring.head;
  ring.t[i] = r[1];
  for (let k = 0; k < 3; k++) ring.a[k][i] = r[6 + k] === null ? NaN : r[6 + k];
  ring.head = (i + 1) % CAP;
  ring.n = Math.min(ring.n + 1, CAP);
}

function drawCharts() {
  const W = chart.width, H = chart.height / 3;
  cg.clearRect(0, 0, W, chart.height);
  if (!ring.n) return;
  const tEnd = ring.t[(ring.head - 1 + CAP) % CAP];
  for (let k = 0; k < 3; k++) {
    const [lo, hi] = RANGES[k], y0 = k * H;
    cg.strokeStyle = '#ddd'; cg.beginPath();
    cg.moveTo(0, y0 + H / 2); cg.lineTo(W, y0 + H / 2); cg.stroke();
    cg.fillStyle = '#555'; cg.font = '12px sans-serif';
    cg.fillText(`${NAMES[k]} [${lo}, ${hi}]°`, 4, y0 + 13);
    cg.strokeStyle = ['#d32f2f', '#388e3c', '#1976d2'][k]; cg.beginPath();
    let prev = null;
    for (let j = ring.n - 1; j >= 0; j--) {
      const i = (ring.head - 1 - j + CAP * 2) % CAP;
      const t = ring.t[i];
      if (tEnd - t > CHART_S) continue;
      const v = ring.a[k][i];
      if (!Number.isFinite(v)) { prev = null; continue; }
      const x = W * (1 - (tEnd - t) / CHART_S), y = y0 + H * (hi - v) / (hi - lo);
      // a wrap (e.g. yaw 179 -> -179) breaks the line instead of crossing the chart
      if (prev === null || Math.abs(v - prev) > (hi - lo) / 2) cg.moveTo(x, y);
      else cg.lineTo(x, y);
      prev = v;
    }
    cg.stroke();
  }
}

// ---- status ---------------------------------------------------------------------------
const fmt = (v, d = 0) => (v === undefined || v === null ? '–' : (typeof v === 'number' ? v.toFixed(d) : String(v)));
function showStatus(s) {
  Object.assign(view.status, s);
  const st = view.status;
  $('state').textContent = st.state || '?';
  $('state').className = 'state ' + (st.state || '');
  $('source').textContent = st.source || '';
  $('error').hidden = !st.error;
  $('error').textContent = st.error || '';
  $('st-mode').textContent = fmt(st.mode);
  $('st-rate').textContent = st.rate_hz ? `${fmt(st.rate_hz, Number.isInteger(st.rate_hz) ? 0 : 2)} Hz` : '–';
  $('st-sample-rate').textContent = st.sample_rate ? `${fmt(st.sample_rate, 1)} Hz` : '–';
  $('st-missed').textContent = fmt(st.missed);
  const c = st.counts || {};
  $('st-rest').textContent = st.rest === undefined ? `– (${fmt(c.rest)})` : `${st.rest ? 'yes' : 'no'} (${fmt(c.rest)})`;
  $('st-mag').textContent = st.mag_rejected === undefined ? `– (${fmt(c.mag_rejected)})`
    : `${st.mag_rejected ? 'yes' : 'no'} (${fmt(c.mag_rejected)})`;
  $('st-cal').textContent = fmt(st.cal_status || st.cal);
  $('st-crc').textContent = fmt(st.crc_errors);
  $('st-dropped').textContent = fmt(st.dropped);
  $('st-garbage').textContent = fmt(st.garbage_bytes);
  $('st-resets').textContent = fmt(st.board_resets);
  $('st-board-link').textContent = fmt(st.board_link_errors);
  if (st.frame) setFrame(st.frame);
  showEstimate();
}

// ---- the WebSocket ----------------------------------------------------------------------
let ws = null;
function connect() {
  ws = new WebSocket(new URL('ws', location.href.replace(/^http/, 'ws')));
  ws.onmessage = (ev) => {
    if (serial) return;  // the page reads the board itself
    const m = JSON.parse(ev.data);
    if (m.type === 'hello') {
      setFrame(m.frame);
      showStatus(m.status);
      for (const r of m.history) { takeRow(r); addToRing(r); }
      if (m.history.length) { pending.push(m.history[m.history.length - 1].slice(0, 10));  // no latency
        view.lastIndex = m.history[m.history.length - 1][0]; }
      if (m.configurable) setupConfig(m.modes);
    } else if (m.type === 'batch') {
      if (m.status) showStatus(m.status);   // first: raw rows are filtered with its references
      for (const r of m.rows) {
        if (view.lastIndex !== null && r[0] !== view.lastIndex + 1) view.gaps += r[0] - view.lastIndex - 1;
        view.lastIndex = r[0];
        view.received++;
        takeRow(r);
        addToRing(r);
        pending.push(r);
      }
    } else if (m.type === 'reply') {
      view.replies.push(m);
      $('cfg-reply').textContent = (m.ok ? '' : 'refused: ') + m.message;
    }
  };
  ws.onclose = () => {
    if (serial) return;
    showStatus({ state: 'server gone', error: 'the strapdown view server stopped (retrying)' });
    setTimeout(connect, 1000);
  };
}

function setupConfig(modes) {
  const sel = $('cfg-mode');
  if (!sel.options.length) for (const m of modes) sel.add(new Option(m, m));
  if (view.status.mode) sel.value = view.status.mode;
  if (view.status.rate_hz) $('cfg-rate').value = view.status.rate_hz;
  $('config').hidden = false;
}
$('config').addEventListener('submit', (ev) => {
  ev.preventDefault();
  ws.send(JSON.stringify({ type: 'config', mode: $('cfg-mode').value, rate_hz: Number($('cfg-rate').value) }));
});

// ---- one display frame ------------------------------------------------------------------
function frame() {
  if (view.paused && pending.length > 1) pending = pending.slice(-1);
  if (pending.length && !view.paused) {
    const r = pending[pending.length - 1];
    if (!fixedPose) setPose(r[2], r[3], r[4], r[5]);
    for (let k = 0; k < 3; k++) $(NAMES[k]).textContent = r[6 + k] === null ? '–' : `${r[6 + k].toFixed(2)}°`;
    view.shown = { index: r[0], t: r[1], q: r.slice(2, 6), euler: r.slice(6, 9) };
    $('roll').dataset.index = r[0];
    $('st-received').textContent = view.received;
    $('st-gaps').textContent = view.gaps;
    const c0 = performance.now();
    drawCharts();
    view.chartMs = performance.now() - c0;
  }
  const r0 = performance.now();
  renderer.render(scene, camera);
  view.renderMs = performance.now() - r0;
  if (pending.length && !view.paused) {
    // latency: from the sample leaving the board to the end of the frame that shows it
    const now = performance.timeOrigin + performance.now();
    for (const r of pending) {
      if (r[10] === undefined) continue;
      const ms = Math.min(LAT_BINS - 1, Math.max(0, Math.floor(now - r[10])));
      latHist[ms]++; view.latN++;
    }
    pending = [];
  }
  view.frames++;
  requestAnimationFrame(frame);
}
// ---- direct Web Serial (Chromium): the page opens the board's port itself ----------------
let serial = null;
function useSerial(name) {
  if (serial) return serial;
  serial = { dec: new proto.Decoder(), conv: new proto.SampleConverter(), n: 0, missed: 0, flags: 0 };
  ring.n = 0; pending = []; view.lastIndex = null;
  $('config').hidden = true;
  showStatus({ source: `Web Serial ${name}`, state: 'streaming', error: null, mode: null, rate_hz: null,
    sample_rate: null, cal: null, cal_status: null, board_link_errors: null, counts: {},
    ref: serial.conv.ref() });
  return serial;
}
// the SI samples of the last raw frames [index, t, gyr, acc, mag] (tests: window.sdSerial.samples())
const sensLog = new Float64Array(CAP * 11);
let sensN = 0;
const euler = new THREE.Euler(), quat = new THREE.Quaternion();
const rateWin = [];
function feedSerial(bytes) {
  const s = useSerial('');
  const now = performance.timeOrigin + performance.now();
  for (const f of s.dec.feed(bytes)) {
    const si = s.conv.row(f);   // counts -> SI (and the converter learns HELLO, ACKs, calibrations)
    if (f.type === proto.CONFIG_ACK) showStatus({ mode: f.fields.mode, rate_hz: f.fields.rate_hz,
      frame: f.fields.frame === 1 ? 'enu' : 'ned', ref: s.conv.ref() });
    if (f.type === proto.STATUS) showStatus({ board_link_errors: f.fields.rx_crc + f.fields.rx_bad,
      cal: `source ${f.fields.cal_src} ${f.fields.cal_hash.toString(16).padStart(4, '0')}, gyro ${f.fields.gyr_cal}` });
    if (si === null) continue;
    const t = si.t;
    const q = f.type === proto.EST ? f.fields.q : [NaN, NaN, NaN, NaN];
    let e = [null, null, null];
    if (q.every(Number.isFinite)) {
      // ZYX angles by three.js (order 'ZYX': R = Rz(yaw) Ry(pitch) Rx(roll))
      euler.setFromQuaternion(quat.set(q[1], q[2], q[3], q[0]).normalize(), 'ZYX');
      e = [euler.x, euler.y, euler.z].map((v) => v * 180 / Math.PI);
    }
    const r = [++s.n, t, ...q.map((v) => (Number.isFinite(v) ? v : null)), ...e, f.fields.flags || 0, now];
    if (f.type === proto.RAW) {
      // no estimate on the board: the WASM filter's, on the SI samples (as the server's rows)
      r.push([...si.gyr, ...si.acc, ...si.mag]);
      sensLog.set([r[0], t, ...r[11]], (sensN % CAP) * 11);
      sensN++;
    }
    takeRow(r);
    s.missed = f.fields.missed; s.flags = r[9];
    addToRing(r); pending.push(r); view.received++;
    rateWin.push(t); while (rateWin.length > 1 && t - rateWin[0] > 2) rateWin.shift();
  }
  const st = s.dec.stats();
  showStatus({ crc_errors: st.corrupted, dropped: st.dropped, garbage_bytes: st.garbage_bytes,
    board_resets: st.resets, missed: s.missed, rest: !!(s.flags & 0x40), mag_rejected: !!(s.flags & 0xa0),
    sample_rate: rateWin.length > 1 ? (rateWin.length - 1) / (rateWin[rateWin.length - 1] - rateWin[0]) : null });
}
window.sdSerial = { feed: (b64) => feedSerial(Uint8Array.from(atob(b64), (c) => c.charCodeAt(0))),
  samples() { const out = [], n = Math.min(sensN, CAP);
    for (let j = sensN - n; j < sensN; j++) {
      out.push(Array.from(sensLog.subarray((j % CAP) * 11, (j % CAP) * 11 + 11), (v) => (Number.isFinite(v) ? v : null)));
    }
    return out; } };
if ('serial' in navigator) {
  $('serial').hidden = false;
  $('serial').addEventListener('click', async () => {
    try {
      const port = await navigator.serial.requestPort();
      await port.open({ baudRate: 115200 });
      const info = port.getInfo();
      useSerial(info.usbVendorId ? `${info.usbVendorId.toString(16)}:${info.usbProductId.toString(16)}` : '');
      if (ws) ws.close();
      while (port.readable) {
        const reader = port.readable.getReader();
        try {
          for (;;) { const { value, done } = await reader.read(); if (done) break; feedSerial(value); }
        } catch (err) { showStatus({ state: 'disconnected', error: String(err) }); }
        finally { reader.releaseLock(); }
      }
      showStatus({ state: 'disconnected' });
    } catch (err) { showStatus({ error: `Web Serial: ${err.message || err}` }); }
  });
}

// pause: the pose, the angles and the charts stay as they are (the stream is still counted)
$('pause').addEventListener('click', () => {
  view.paused = !view.paused;
  $('pause').textContent = view.paused ? 'resume' : 'pause';
  $('pause').dataset.paused = view.paused ? '1' : '';
});
connect();
requestAnimationFrame(frame);
