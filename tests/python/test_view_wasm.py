"""The C core compiled to WebAssembly (make view-wasm, clang's wasm32 target) against the
host's float32 core: the same float32 inputs, the same filters, within 1e-4 deg."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from view_helpers import turning_log

from strapdown import attitude, io

REPO = Path(__file__).resolve().parents[2]
RUNNER = """
import { load } from %s;
import { readFileSync } from 'node:fs';
const job = JSON.parse(readFileSync(0, 'utf8'));
const core = await load(readFileSync(job.wasm));
const F = (a) => Float32Array.from(a.flat());
const out = {};
for (const f of job.filters) {
  const r = core.run(f, F(job.t), F(job.gyr), F(job.acc), F(job.mag), F(job.acc_ref), F(job.mag_ref));
  out[f] = { rc: r.rc, q: Array.from(r.q, (v) => (Number.isFinite(v) ? v : null)), flags: Array.from(r.flags) };
}
console.log(JSON.stringify(out));
"""


def quat_angle_deg(a, b):
    """Rotation angle between unit quaternions (rows), float64, by atan2 (not the arccos of
    a float32 dot product, which cannot resolve 1e-4 deg)."""
    from scipy.spatial.transform import Rotation
    ra = Rotation.from_quat(np.asarray(a, float)[:, [1, 2, 3, 0]])
    rb = Rotation.from_quat(np.asarray(b, float)[:, [1, 2, 3, 0]])
    return np.degrees((ra.inv() * rb).magnitude())


def test_wasm_filters_agree_with_the_host_float32_core(tmp_path):
    for tool in ("clang", "node"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} not installed (make sysdeps: clang lld wasi-libc nodejs)")
    r = subprocess.run(["make", "-s", "-C", str(REPO), "view-wasm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    log = tmp_path / "turn.csv"
    turning_log(log, seconds=20.0, rate=100.0)
    rec = io.load(str(log))
    # noise, so the filters' gating and updates are exercised as on a real board
    rng = np.random.default_rng(3)
    gyr = rec.gyr + rng.normal(0, 0.01, rec.gyr.shape)
    acc = rec.acc + rng.normal(0, 0.05, rec.acc.shape)
    mag = rec.mag + rng.normal(0, 0.3, rec.mag.shape)
    inp, _ = attitude.prepare(gyr, acc, mag, t=rec.t, frame="ned", precision="float32")
    filters = ["triad", "ekf", "ekf_rw", "mekf"]
    host = attitude.run(inp, filters)
    job = {"wasm": str(REPO / "build/wasm/sd_core.wasm"), "filters": filters,
           **{k: getattr(inp, k).tolist() for k in ("t", "gyr", "acc", "mag", "acc_ref", "mag_ref")}}
    script = tmp_path / "run.mjs"
    script.write_text(RUNNER % json.dumps((REPO / "python/strapdown/view/static/sd_core.mjs").as_uri()))
    out = subprocess.run(["node", str(script)], input=json.dumps(job), capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    for f in filters:
        assert res[f]["rc"] == 0
        qw = np.array([np.nan if v is None else v for v in res[f]["q"]], float).reshape(-1, 4)
        qh = host[f].q
        ok = np.all(np.isfinite(qh), axis=1)
        assert ok.sum() > 0.9 * len(qh)
        assert np.array_equal(ok, np.all(np.isfinite(qw), axis=1)), f
        assert np.array_equal(np.asarray(res[f]["flags"]), host[f].flags), f
        # (the JS loader mapping ekf to ekf_rw's entry point fails here by 0.2 deg: tried)
        assert quat_angle_deg(qw[ok], qh[ok]).max() <= 1e-4, (f, quat_angle_deg(qw[ok], qh[ok]).max())
