"""Allan deviation benchmark: the C engine against allantools.oadev on the
paper's 720,000 x 9 array (octave and 20 per decade), then the streaming
cases: 24 h and 100 h at 1 kHz on 6 channels fed as raw f32 on stdin of
`strapdown allan` (throughput and peak memory of that process).

    .venv/bin/python bench/bench_allan.py [--quick] [--skip-100h]
"""
from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time

import numpy as np

from strapdown.analysis.allan import allan_deviation, tau_grid

FS = 50.0


def paper_array(n=720000, seed=0):
    """Static-IMU-like data: white + random walk, offsets of gravity and field."""
    rng = np.random.default_rng(seed)
    sig = np.array([1.1e-3] * 3 + [3e-2] * 3 + [0.2] * 3)
    off = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -9.81, 20.0, 0.0, 45.0])
    y = rng.standard_normal((n, 9)) * sig + off
    y += np.cumsum(rng.standard_normal((n, 9)) * sig * 1e-3, axis=0)
    return y


def best(f, reps):
    """Best wall and CPU time of reps runs (CPU time is robust to a loaded host)."""
    wall, cpu = [], []
    out = None
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu), out


def versus_allantools(reps):
    import allantools
    y = paper_array()
    n = len(y)
    rows = []
    for grid, max_tau in (("octave", None), (20, None), ("octave", 3600.0), (20, 3600.0)):
        m = tau_grid(n, FS, grid, max_tau)
        taus = m / FS
        w_at, c_at, ref = best(lambda: [allantools.oadev(y[:, c], rate=FS, data_type="freq", taus=taus)
                                        for c in range(9)], reps)
        w1, c1, r1 = best(lambda: allan_deviation(y, FS, taus=grid, max_tau=max_tau), reps)
        w2, _, r2 = best(lambda: allan_deviation(y, FS, taus=grid, max_tau=max_tau, threads=2), reps)
        rel = max(float(np.max(np.abs(r.adev[:, c] / ref[c][1] - 1))) for r in (r1, r2) for c in range(9))
        label = f"{grid}" + (" / per dec" if grid == 20 else "")
        rows.append((label, "(N-1)/2" if max_tau is None else "1 h", len(taus), w_at, c_at, w1, c1, w2, rel))
        print(f"  {label}: allantools {c_at:.3f} s CPU, ours {c1:.3f} s CPU", flush=True)
    print(f"\n720,000 x 9 array at 50 Hz (best of {reps}; CPU = process time, wall = elapsed)")
    print(f"{'grid':<14}{'max tau':>8}{'taus':>6}{'at CPU':>9}{'ours CPU':>10}{'CPU ratio':>11}"
          f"{'at wall':>9}{'ours wall':>10}{'2 thr wall':>11}{'wall ratio':>11}{'2 thr ratio':>12}{'max rel diff':>14}")
    for g, mt, k, wa, ca, w1, c1, w2, rel in rows:
        print(f"{g:<14}{mt:>8}{k:>6}{ca:>8.3f}s{c1:>9.3f}s{ca / c1:>10.1f}x{wa:>8.3f}s{w1:>9.3f}s{w2:>10.3f}s"
              f"{wa / w1:>10.1f}x{wa / w2:>11.1f}x{rel:>14.1e}")
    return rows


def stream_case(hours, rate=1000, channels=6, chunk=1 << 16, seed=1):
    """Generates raw f32 rows here and pipes them to `strapdown allan -` (a child):
    its wall time, its own CPU time (the generator excluded), rows per CPU second and
    peak RSS. Nothing is written to disk."""
    n = int(hours * 3600 * rate)
    # /usr/bin/time reports the child's own peak RSS (ru_maxrss of a forked child would
    # include the pages it inherited from this process before exec)
    cmd = ["/usr/bin/time", "-f", "maxrss_kb=%M user_s=%U sys_s=%S", sys.executable, "-m", "strapdown.cli.main", "allan", "-", "--format", "f32le", "--channels",
           str(channels), "--rate", str(rate), "--no-progress"]
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    sent = 0
    walk = np.zeros(channels, np.float32)
    while sent < n:
        k = min(chunk, n - sent)
        # fresh white noise in every chunk (a repeated block would be a periodic signal the
        # noise fit rightly refuses) plus a bias random walk stepping once per chunk
        x = rng.standard_normal((k, channels), dtype=np.float32) * np.float32(1e-3)
        walk += rng.standard_normal(channels).astype(np.float32) * 1e-5
        p.stdin.write((x + walk).astype("<f4").tobytes())
        sent += k
    p.stdin.close()
    out, err = p.stdout.read(), p.stderr.read()
    p.wait()
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(err.decode())
    tail = err.decode().rsplit("maxrss_kb=", 1)[1].split()
    peak = float(tail[0]) / 1024  # MB
    cpu = float(tail[1].split("=")[1]) + float(tail[2].split("=")[1])  # the child's CPU time
    line = out.decode().splitlines()[0]
    return n, wall, cpu, peak, line


def engine_throughput(hours=2, rate=1000, channels=6):
    """In-process engine only (data already in memory, octave taus to (N-1)/2)."""
    from strapdown.analysis.allan import AllanStream
    n = int(hours * 3600 * rate)
    rng = np.random.default_rng(2)
    chunk = (rng.standard_normal((1 << 20, channels)) * 1e-3)
    t0, c0 = time.perf_counter(), time.process_time()
    s = AllanStream(channels, rate, n=n)
    done = 0
    while done < n:
        k = min(len(chunk), n - done)
        s.push(chunk[:k])
        done += k
    s.result()
    return n, time.perf_counter() - t0, time.process_time() - c0, len(s.m), s.mem_bytes / 2**20


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="1 repetition, short streams")
    ap.add_argument("--skip-100h", action="store_true")
    a = ap.parse_args()
    import allantools
    print(f"host: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
          f"numpy {np.__version__}, allantools {allantools.__version__}")
    versus_allantools(1 if a.quick else 3)
    n, dt, cpu, taus, mb = engine_throughput(0.2 if a.quick else 2)
    print(f"\nengine alone, 6 channels, {taus} octave taus: {n:,} rows in {cpu:.2f} s CPU ({dt:.2f} s wall) = "
          f"{n / cpu / 1e6:.2f} M rows/s ({n * 6 / cpu / 1e6:.1f} M values/s) per CPU second, "
          f"engine memory {mb:.0f} MB")
    cases = [0.1] if a.quick else [24] + ([] if a.skip_100h else [100])
    print("\nstream: raw f32 on stdin of `strapdown allan - --format f32le --channels 6 --rate 1000`")
    print(f"{'hours':>6}{'rows':>14}{'wall s':>9}{'CPU s':>8}{'M rows/CPU s':>14}{'peak RSS MB':>13}  result")
    for h in cases:
        n, wall, cpu, peak, line = stream_case(h)
        print(f"{h:>6g}{n:>14,}{wall:>9.1f}{cpu:>8.1f}{n / cpu / 1e6:>14.2f}{peak:>13.0f}  {line}")


if __name__ == "__main__":
    main()
