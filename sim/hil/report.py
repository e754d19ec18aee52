#!/usr/bin/env python3
"""Writes build/firmware/report.json from avr-size of the sketch and the bench
ELF's cycle counts (hil_sim --bench). Standard library only (no venv needed)."""
import argparse
import json
import subprocess
import sys


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--elf", required=True)
    ap.add_argument("--cycles", required=True, action="append",
                    help="hil_sim --bench output (repeatable: sections are merged)")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    out = subprocess.run(["avr-size", a.elf], capture_output=True, text=True, check=True).stdout
    text, data, bss = (int(x) for x in out.splitlines()[1].split()[:3])
    sec = {}
    for path in a.cycles:
        lines = [ln for ln in open(path) if ln.lstrip().startswith("{")]
        bench = json.loads(lines[-1])
        for k, v in bench["sections"].items():
            sec.setdefault(k, v)  # the first ELF's figure for shared pieces
    rep = {
        "f_cpu": bench["f_cpu"],
        "flash_bytes": text + data,  # .text + .data initialisers, both in flash
        "ram_bytes": data + bss,     # static RAM: Serial buffers included (no Wire: own TWI master)
        "cycles": {"triad": sec["triad"]["median"], "ekf_step": sec["ekf_step"]["median"],
                   "ekf_rw_step": sec["ekf_rw_step"]["median"]},
        "cycles_max": {"triad": sec["triad"]["max"], "ekf_step": sec["ekf_step"]["max"],
                       "ekf_rw_step": sec["ekf_rw_step"]["max"]},
        "sections": sec,
    }
    with open(a.output, "w") as fh:
        json.dump(rep, fh, indent=2)
    c = rep["cycles"]
    print(f"flash {rep['flash_bytes']} B, RAM {rep['ram_bytes']} B; cycles: triad {c['triad']:.0f}, "
          f"ekf_step {c['ekf_step']:.0f}, ekf_rw_step {c['ekf_rw_step']:.0f} -> {a.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
