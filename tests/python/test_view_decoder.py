"""The page's JS protocol decoder (view/static/sd_protocol.mjs, run in node) against the
Python decoder, byte for byte, on the simulated board's captures: clean and corrupted."""
from __future__ import annotations

import base64
import json
import shutil
import subprocess

import numpy as np
import pytest
from view_helpers import hil_capture

from strapdown.io import serial_protocol as sp
from strapdown.view.server import STATIC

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
                if k in ("source", "result", "cfg_src", "cal_src", "gyr_cal") and isinstance(pv, str):
                    continue  # Python names these codes; the JS keeps the numbers
                assert v == pv, (name, f.name, k)
    # the corrupted cases did exercise the counters (a JS decoder that drops a trailing A5
    # at a chunk end fails above: tried)
    assert sum(o["stats"]["corrupted"] for o in res["out"]) > 20
    assert sum(o["stats"]["garbage_bytes"] for o in res["out"]) > 3000
