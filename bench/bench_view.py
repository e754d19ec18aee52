"""Live view benchmark: the simulated board at 100 Hz (`strapdown view --hil`) watched by
the page in headless Chromium, for a run of --minutes (default 10).

Figures: end-to-end latency from a sample leaving the simulated board (its board time
mapped to the wall clock: the moment a real board would send it) to the end of the
display frame that draws its pose (median, p99, from the page's 1 ms histogram);
samples lost between board and page (board sequence gaps counted by the decoder, and
index gaps counted by the page); the page's JS heap after a forced GC, every 30 s;
display frames per second. Same run, same machine: the replay source at 100 Hz as the
peer (no simulator: the server and page alone).

    .venv/bin/python bench/bench_view.py [--minutes 10] [--skip-replay]
"""
from __future__ import annotations

import argparse
import json
import platform
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def start_view(*args):
    p = subprocess.Popen([sys.executable, "-m", "strapdown.cli.main", "view", *map(str, args),
                          "--http-port", "0"], stdout=subprocess.PIPE, text=True)
    m = re.search(r"(http://\S+)/\?token=(\w+)", p.stdout.readline())
    return p, m.group(1), m.group(2)


def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    o = webdriver.ChromeOptions()
    o.binary_location = "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--disable-gpu-compositing", "--window-size=1100,900", "--enable-precise-memory-info",
              "--js-flags=--expose-gc"):
        o.add_argument(a)
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=o)


def watch(d, base, token, seconds, warmup=10.0):
    d.get(f"{base}/?token={token}")
    t_end = time.monotonic() + 60
    while d.execute_script("return window.sdView.received") < 100:
        if time.monotonic() > t_end:
            raise SystemExit("no samples reached the page")
        time.sleep(0.5)
    time.sleep(warmup)  # page load, shader compilation, the first frames
    d.execute_script("window.sdView.resetStats()")
    s0 = d.execute_script("return window.sdView.stats()")
    t0 = time.monotonic()
    heap = []
    while time.monotonic() - t0 < seconds:
        d.execute_script("if (window.gc) gc()")
        heap.append((round(time.monotonic() - t0), d.execute_script("return window.sdView.stats()")["heap"]))
        time.sleep(min(30.0, max(0.0, seconds - (time.monotonic() - t0))))
    s1 = d.execute_script("return window.sdView.stats()")
    st = json.loads(urllib.request.urlopen(f"{base}/{token}/api/status").read())
    d.execute_script("if (window.gc) gc()")
    heap.append((round(time.monotonic() - t0), d.execute_script("return window.sdView.stats()")["heap"]))
    wall = time.monotonic() - t0
    return {"seconds": round(wall, 1), "samples": s1["received"] - s0["received"],
            "page_gaps": s1["gaps"] - s0["gaps"], "board_dropped": st.get("dropped"),
            "crc_errors": st.get("crc_errors"), "missed_deadlines": st.get("missed"),
            "lat_median_ms": s1["latMedian"], "lat_p99_ms": s1["latP99"], "lat_n": s1["latN"],
            "fps": round((s1["frames"] - s0["frames"]) / wall, 1),
            "heap_mb": [(t, round(h / 2**20, 2)) for t, h in heap]}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--skip-replay", action="store_true")
    a = ap.parse_args()
    secs = a.minutes * 60
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}; "
          f"{a.minutes:g} min per source")
    with tempfile.TemporaryDirectory() as tmp:
        traj = Path(tmp) / "traj.csv"
        subprocess.run([sys.executable, "-m", "strapdown.cli.main", "simulate", "--rate", "200",
                        "--duration", f"{secs + 60:.0f}", "-o", str(traj)], check=True,
                       capture_output=True)
        d = browser()
        try:
            runs = [("hil, ekf, 100 Hz", ["--hil", traj, "--rate", "100", "--mode", "ekf"])]
            if not a.skip_replay:
                rep = Path(tmp) / "rep.csv"
                subprocess.run([sys.executable, "-m", "strapdown.cli.main", "simulate", "--rate", "100",
                                "--duration", f"{secs + 60:.0f}", "-o", str(rep)], check=True,
                               capture_output=True)
                runs.append(("replay, ekf_rw on the host, 100 Hz", ["--replay", rep]))
            for name, args in runs:
                p, base, token = start_view(*args)
                try:
                    r = watch(d, base, token, secs)
                finally:
                    p.terminate()
                    p.wait(30)
                print(f"{name}: {json.dumps(r)}", flush=True)
        finally:
            d.quit()
    return 0


if __name__ == "__main__":
    sys.exit(main())
