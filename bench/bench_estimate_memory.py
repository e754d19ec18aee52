"""Memory and time of `strapdown estimate` on a long CSV log: the streamed CLI
(default filter mekf, and --filter all) beside the whole-file path (io.load +
attitude.run + write_estimates, the log and every result in memory), each in
its own process; peak RSS from /usr/bin/time (a child forked from this script
would count this script's pages in its own rusage high-water mark). Also checks that the
streamed and whole-file outputs are the same bytes.

    .venv/bin/python bench/bench_estimate_memory.py [--rows 2000000] [--dir DIR]
"""
from __future__ import annotations

import argparse
import filecmp
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

WHOLE = """
import sys
from strapdown import attitude, io
from strapdown.io.estimates import write_estimates
rec = io.load(sys.argv[1], require_mag=False)
inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, mag_ref=rec.meta.get("mag_ref_ned"))
names = None if sys.argv[3] == "all" else [sys.argv[3]]
write_estimates(sys.argv[2], rec.t, attitude.run(inp, names, {"gyro": {"q0": None}}))
"""


def make_log(path: Path, rows: int, rate: float = 200.0) -> None:
    """A simulated hand-held log (strapdown.sensors.simulate), written in pieces."""
    from strapdown.recording import write_csv
    from strapdown.sensors import simulate
    rec = simulate("random", rate=rate, duration=rows / rate, seed=7)
    write_csv(rec.slice(slice(0, rows)), path)


def measure(cmd: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one process, through GNU time."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        t0 = time.perf_counter()
        p = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", tf.name, *cmd],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        if p.returncode:
            sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
        return wall, float(tf.read().split()[-1]) / 1024.0  # kB


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=2_000_000)
    ap.add_argument("--dir", help="where the log is written (default: a temporary directory)")
    ap.add_argument("--skip-whole", action="store_true", help="only the streamed runs")
    args = ap.parse_args()
    d = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="strapdown_bench_"))
    d.mkdir(parents=True, exist_ok=True)
    log = d / f"log_{args.rows}.csv"
    if not log.exists():
        t0 = time.perf_counter()
        make_log(log, args.rows)
        print(f"wrote {log} ({log.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t0:.0f} s",
              flush=True)
    py = sys.executable
    rows = []
    for filt in ("mekf", "all"):
        out_s, out_w = d / f"stream_{filt}.csv", d / f"whole_{filt}.csv"
        wall, rss = measure([py, "-m", "strapdown.cli.main", "estimate", str(log), "-o", str(out_s),
                             "--filter", filt])
        rows.append((f"`strapdown estimate --filter {filt}` (streamed)", wall, rss))
        print(rows[-1], flush=True)
        if not args.skip_whole:
            wall, rss = measure([py, "-c", WHOLE, str(log), str(out_w), filt])
            rows.append((f"whole-file path, {filt} (io.load + attitude.run)", wall, rss))
            print(rows[-1], flush=True)
            same = filecmp.cmp(out_s, out_w, shallow=False)
            print(f"  outputs identical: {same}", flush=True)
            if not same:
                sys.exit("streamed and whole-file outputs differ")
            out_w.unlink()
        out_s.unlink()
    print(f"\n{args.rows:,} rows, {log.stat().st_size / 1e6:.0f} MB CSV; {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, numpy {np.__version__}\n")
    print("| run | wall time (s) | peak RSS (MB) |\n|---|---:|---:|")
    for name, wall, rss in rows:
        print(f"| {name} | {wall:.1f} | {rss:.0f} |")


if __name__ == "__main__":
    main()
