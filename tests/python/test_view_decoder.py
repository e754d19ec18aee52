"""The page's JS protocol decoder (view/static/sd_protocol.mjs, run in node) against the
Python decoder, byte for byte, on the simulated board's captures: clean and corrupted."""
from __future__ import annotations

import base64
import json
import shutil
import struct
import subprocess

import numpy as np
import pytest
from view_helpers import hil_capture

from strapdown.io import serial_protocol as sp
from strapdown.view.server import STATIC

# a board's calibration: offsets and matrices far from the identity
CAL = {"gyr_offset": [0.01, -0.02, 0.005], "acc_offset": [0.3, -0.2, 0.15],
       "acc_matrix": [1.02, 0.01, -0.02, 0.0, 0.98, 0.03, 0.01, -0.01, 1.01],
       "mag_offset": [12.5, -7.25, 30.0],
       "mag_matrix": [1.1, 0.05, 0.0, 0.05, 0.9, -0.04, 0.0, -0.04, 1.05],
       "gyr_matrix": [1.03, 0.02, -0.01, 0.0, 0.97, 0.015, 0.01, 0.0, 1.02]}

RUNNER = """
import { Decoder, PAYLOAD_LEN } from %s;
import { readFileSync } from 'node:fs';
const job = JSON.parse(readFileSync(0, 'utf8'));
const out = [];
for (const c of job.cases) {
  const data = Buffer.from(c.data, 'base64');
  const d = new Decoder(), frames = [];
  let k = 0;
  for (const n of c.chunks) {
    for (const f of d.feed(new Uint8Array(data.subarray(k, k + n)))) {
      frames.push([f.type, f.seq, f.t_us, Buffer.from(f.payload).toString('hex'), f.fields]);
    }
    k += n;
  }
  out.push({ frames, stats: d.stats() });
}
console.log(JSON.stringify({ out, lens: PAYLOAD_LEN }));
"""


def python_decode(data: bytes, chunks):
    d, frames, k = sp.Decoder(), [], 0
    for n in chunks:
        frames += d.feed(data[k:k + n])
        k += n
    return frames, d.stats()


def corrupted(uart: bytes, rng) -> dict[str, bytes]:
    b = bytearray(uart)
    flips = bytearray(b)
    for p in rng.choice(len(b), 40, replace=False):
        flips[p] ^= 1 << int(rng.integers(8))
    cut = bytearray(b)
    for p in sorted(rng.choice(len(b), 25, replace=False), reverse=True):
        del cut[p]  # bytes lost on the line
    junk = bytearray(b)
    for p in sorted(rng.choice(len(b), 15, replace=False), reverse=True):
        junk[p:p] = bytes([0xA5, 0x5A, 0x11, 50]) + rng.integers(0, 256, 9, dtype=np.uint8).tobytes()
    return {"clean": uart, "bit flips": bytes(flips), "lost bytes": bytes(cut),
            "false syncs": bytes(junk), "truncated": uart[:len(uart) - 37],
            "noise": rng.integers(0, 256, 3000, dtype=np.uint8).tobytes() + uart[:2000]}


@pytest.fixture(scope="module")
def node():
    exe = shutil.which("node") or shutil.which("nodejs")
    if exe is None:
        pytest.fail("node not installed (apt-get install nodejs)")
    return exe


@pytest.mark.hil
def test_js_decoder_agrees_with_python_on_board_captures(tmp_path, node):
    _, uart = hil_capture(tmp_path, seconds=3.0, rate=100)
    rng = np.random.default_rng(7)
    # the board's answer to a CALIB (the capture has none): a CALIB_ACK in the middle
    ack = sp.encode_frame(sp.CALIB_ACK, 77, 123456, bytes([0, 2]) + struct.pack("<H", sp.calib_hash(CAL))
                          + sp.pack_calib(CAL))
    fr = sp.Decoder().feed(uart)
    mid = fr[len(fr) // 2]
    pos = uart.find(sp.encode_frame(mid.type, mid.seq, mid.t_us, mid.payload))
    assert pos > 0
    uart = uart[:pos] + ack + uart[pos:]
    cases = []
    for name, data in corrupted(uart, rng).items():
        for chunking in ("whole", "random"):
            if chunking == "whole":
                chunks = [len(data)]
            else:  # chunk boundaries anywhere, inside frames and syncs
                chunks, left = [], len(data)
                while left:
                    n = int(min(left, rng.integers(1, 80)))
                    chunks.append(n)
                    left -= n
            cases.append((name, data, chunks))
    job = {"cases": [{"data": base64.b64encode(d).decode(), "chunks": c} for _, d, c in cases]}
    mod = json.dumps((STATIC / "sd_protocol.mjs").as_uri())
    script = tmp_path / "run.mjs"
    script.write_text(RUNNER % mod)
    r = subprocess.run([node, str(script)], input=json.dumps(job), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert {int(k): v for k, v in res["lens"].items()} == sp.PAYLOAD_LEN
    for (name, data, chunks), js in zip(cases, res["out"]):
        frames, stats = python_decode(data, chunks)
        assert js["stats"] == stats, name
        assert len(js["frames"]) == len(frames), name
        for f, (typ, seq, t_us, payload, fields) in zip(frames, js["frames"]):
            assert (typ, seq, t_us, payload) == (f.type, f.seq, f.t_us, f.payload.hex()), name
            for k, v in fields.items():  # every field the JS decodes, as Python decodes it
                pv = f.fields[k]
                pv = list(pv) if isinstance(pv, tuple) else pv
                pv = pv.hex() if isinstance(pv, bytes) else pv  # record, data: hex in the JS
                if k in ("source", "result", "cfg_src", "cal_src", "gyr_cal") and isinstance(pv, str):
                    continue  # Python names these codes; the JS keeps the numbers
                assert v == pv, (name, f.name, k)
    # the corrupted cases did exercise the counters (a JS decoder that drops a trailing A5
    # at a chunk end fails above: tried)
    assert sum(o["stats"]["corrupted"] for o in res["out"]) > 20
    assert sum(o["stats"]["garbage_bytes"] for o in res["out"]) > 3000


CONV_RUNNER = """
import { Decoder, SampleConverter } from %s;
import { readFileSync } from 'node:fs';
const data = Buffer.from(readFileSync(0, 'utf8'), 'base64');
const d = new Decoder(), c = new SampleConverter(), rows = [];
for (const f of d.feed(new Uint8Array(data))) {
  const r = c.row(f);
  if (r) rows.push([r.t, ...r.gyr, ...r.acc, ...r.mag, r.cal_known ? 1 : 0].map((v) => (Number.isFinite(v) ? v : null)));
}
console.log(JSON.stringify({ rows, ref: c.ref() }));
"""


def raw_frame(seq, t_us, counts, cal_hash, gyr_off16=(0, 0, 0), status=0, cal=0x05):
    return sp.encode_frame(sp.RAW, seq, t_us, struct.pack("<BH9h", status, 0, *counts)
                           + struct.pack("<BH3h", cal, cal_hash, *gyr_off16))


def status_frame(seq, cal_hash, chunk, record):
    data = record[chunk * sp.CAL_CHUNK:(chunk + 1) * sp.CAL_CHUNK]
    return sp.encode_frame(sp.STATUS, seq, 0, struct.pack("<BBHBBHHHHHHHB", 1, 2, cal_hash, 2, 1, 0, 0, 0,
                                                          0, 0, 0, 0, chunk) + data)


def test_js_sample_converter_agrees_with_python(tmp_path, node):
    """Counts -> SI in the page (SampleConverter of sd_protocol.mjs) against the Python
    converter on a stream that uses all it reads: the HELLO's scale factors, the RAW frames'
    own gyro offsets, a calibration from a CALIB_ACK, another learned from the STATUS chunks
    (unknown, NaN, until the last), a stale chunk, an unknown hash, sensor error bits, the
    32-bit clock wrapping, a board reset and CONFIG_ACK's field and frame. (A JS converter
    that leaves out the 3x3 matrices (the gyro's too), or reads gyr_off16 as whole counts, fails here: tried.)"""
    rng = np.random.default_rng(3)
    cal2 = {k: (np.asarray(v) * 0.9).tolist() for k, v in CAL.items()}
    rec1, rec2 = sp.pack_calib(CAL), sp.pack_calib(cal2)
    h0, h1, h2 = sp.calib_hash(sp.default_calib()), sp.calib_hash(rec1), sp.calib_hash(rec2)
    hello = sp.encode_frame(sp.HELLO, 0, 1000, struct.pack("<BBBBIfffBBH", 2, 1, 7, 15, 16_000_000,
                                                          0.04, 0.0012, 0.095, 1, 0, 0))
    cfg = sp.default_config() | {"mode": "raw", "frame": 1, "mag_ref": [18.5, -1.25, 40.0]}
    out = bytearray(hello + sp.encode_frame(sp.CONFIG_ACK, 1, 2000, bytes([1, 0]) + sp.pack_config(cfg)))
    seq, t = 2, 2**32 - 60_000          # the clock wraps after a few samples

    def raw(h, status=0):
        nonlocal seq, t
        counts = rng.integers(-2000, 2000, 9)
        out.extend(raw_frame(seq, t % 2**32, counts, h, tuple(rng.integers(-300, 300, 3)), status))
        seq, t = seq + 1, t + 20_000

    for _ in range(3):
        raw(h0)
    raw(h1)                              # not known yet: NaN acc/mag
    out.extend(sp.encode_frame(sp.CALIB_ACK, seq, 0, bytes([0, 2]) + struct.pack("<H", h1) + rec1))
    for st in (0, sp.ST_ACC_ERR, sp.ST_GYR_ERR, sp.ST_MAG_OVF, 0):
        raw(h1, st)
    out.extend(status_frame(seq, h2, 0, rec1))   # a stale chunk (another record's bytes)
    for k in range(1, sp.CAL_CHUNKS):
        out.extend(status_frame(seq, h2, k, rec2))
        raw(h2)                          # still unknown: the stale chunk spoils the record
    for k in range(sp.CAL_CHUNKS):
        out.extend(status_frame(seq, h2, k, rec2))
        raw(h2)
    raw(0x1234)                          # never announced
    out.extend(hello)                    # a board reset: time goes on after the last sample
    seq, t = 1, 5000
    for _ in range(3):
        raw(h2)
    data = bytes(out)
    dec, conv = sp.Decoder(), sp.SampleConverter()
    py = [r for r in (conv.row(f) for f in dec.feed(data)) if r is not None]
    assert dec.crc_errors == 0 and len(py) == 12 + 2 * sp.CAL_CHUNKS
    known = [r["cal_known"] for r in py]
    assert known.count(False) == 2 * sp.CAL_CHUNKS and known[-1]
    script = tmp_path / "conv.mjs"
    script.write_text(CONV_RUNNER % json.dumps((STATIC / "sd_protocol.mjs").as_uri()))
    r = subprocess.run([node, str(script)], input=base64.b64encode(data).decode(), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    js = np.array([[np.nan if v is None else v for v in row] for row in res["rows"]], float)
    ref = np.array([[x["t"], *x["gyr"], *x["acc"], *x["mag"], x["cal_known"]] for x in py], float)
    assert js.shape == ref.shape
    assert np.array_equal(np.isnan(js), np.isnan(ref))
    ok = ~np.isnan(ref)
    np.testing.assert_allclose(js[ok], ref[ok], rtol=1e-12, atol=1e-12)
    assert res["ref"] == {"acc": [0, 0, 1], "mag": list(np.float32(cfg["mag_ref"]).astype(float))}
