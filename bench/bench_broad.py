"""Accuracy on the BROAD trials (Laidig et al. 2021): total / heading /
inclination RMSE (deg, movement samples) per trial and per BROAD group for
Strapdown's filters and the installed baselines, all in the same run.

    .venv/bin/python bench/bench_broad.py [BROAD_DIR] [--write-docs]

Methods: mekf (recommended, C defaults), mekf with latency 0, the paper's ekf
and ekf_rw, VQF (default parameters), VQF with its output propagated like mekf's
(over mekf's default output time, latency + (sample_delay - 1/2) dt = 4 ms,
through the core's kinematics, for a like-for-like comparison), x-io Fusion (imufusion, default settings). Metrics and readers are
strapdown.analysis.evaluate and strapdown.io (one implementation)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from _docs import write_section

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DIR = REPO.parent / "shared" / "data" / "broad"

import strapdown.attitude.mekf  # noqa: E402,F401  (registers "mekf")
from strapdown import io, pipeline  # noqa: E402
from strapdown.analysis import evaluate as ev  # noqa: E402
from strapdown.attitude import core as _core  # noqa: E402

FILTERS = ["mekf", "ekf", "ekf_rw"]
METHODS = ["mekf", "mekf (latency 0)", "vqf", "vqf + latency", "imufusion", "ekf", "ekf_rw"]
LATENCY = 0.004  # s, mekf's default (docs/filters.md)


def vqf_with_latency(rec, latency: float) -> np.ndarray:
    """VQF 9D (default parameters) propagated over `latency` with its own bias
    estimate: mekf's default output prediction (sample_delay 1/2 cancels the
    half step), so both are compared alike."""
    import vqf
    out = vqf.VQF(1.0 / rec.rate).updateBatch(ev._clean(rec.gyr), ev._clean(rec.acc),
                                              ev._clean(rec.mag))
    q = np.ascontiguousarray(out["quat9D"], float)
    w = np.ascontiguousarray(ev._clean(rec.gyr) - out["bias"])
    h = latency
    return np.asarray(_core.core("float64").kin_step(q, w, np.full(len(q), h)))


def run(broad_dir: Path) -> ev.Evaluation:
    files = sorted(broad_dir.glob("*.mat")) + sorted(broad_dir.glob("*.hdf5"))
    if not files:
        sys.exit(f"no BROAD trials in {broad_dir}")
    result = ev.Evaluation()
    for f in files:
        rec = io.load(f)
        qs, _ = pipeline.estimate_all(rec, filters=FILTERS, baselines=["vqf", "imufusion"])
        qs["mekf (latency 0)"] = pipeline.estimate_all(
            rec, filters=["mekf"], baselines=[], params={"mekf": {"latency": 0.0}})[0]["mekf"]
        qs["vqf + latency"] = vqf_with_latency(rec, LATENCY)
        res, _ = ev.score(rec, {m: qs[m] for m in METHODS if m in qs})
        ev.add_trial(result, f.stem, res)
        result.trial_groups[f.stem] = ev.broad_groups(f) or []
    result.methods = [m for m in METHODS if m in result.methods]
    return ev.finish(result)


def cell(d: dict, digits: int = 2) -> str:
    return " / ".join(f"{d[k + '_rmse_deg']:.{digits}f}" for k in ev.METRICS)


def tables(r: ev.Evaluation) -> str:
    ms = r.methods
    head = "| | " + " | ".join(ms) + " |\n|---|" + "---|" * len(ms) + "\n"
    lines = ["Per trial, total / heading / inclination RMSE in degrees:", "", head.rstrip("\n")]
    for name, res in r.trials.items():
        lines.append(f"| {name} | " + " | ".join(cell(res[m]) for m in ms) + " |")
    lines.append(f"| **mean of {len(r.trials)}** | " + " | ".join(f"**{cell(r.mean[m], 3)}**" for m in ms) + " |")
    lines += ["", "Per BROAD group (means over the trials of the group present here):", "",
              head.rstrip("\n")]
    for g, res in r.groups.items():
        n = res[ms[0]]["trials"]
        lines.append(f"| {g} ({n}) | " + " | ".join(cell(res[m]) for m in ms) + " |")
    return "\n".join(lines) + "\n"


def write_docs(text: str) -> None:
    write_section('Accuracy on BROAD', text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("broad_dir", nargs="?", type=Path, default=DEFAULT_DIR)
    ap.add_argument("--write-docs", action="store_true",
                    help="replace the '## Accuracy on BROAD' section of docs/benchmarks.md")
    a = ap.parse_args(argv)
    t0 = time.time()
    r = run(a.broad_dir)
    intro = (f"`.venv/bin/python bench/bench_broad.py --write-docs` ({len(r.trials)} trials of "
             f"`../shared/data/broad`, float64 core, one run, {time.time() - t0:.0f} s). Metrics of "
             "Laidig et al. 2021 (`strapdown.analysis.evaluate`): RMSE over the `movement` samples, "
             "NaN reference ignored; every method with its default parameters, the same for all "
             "trials. `mekf` propagates its output over the sample timing (4 ms by default: "
             "latency + (sample_delay - 1/2) dt; docs/filters.md); `vqf + latency` "
             "applies the same propagation to VQF's output, "
             "`mekf (latency 0)` switches it off, so the filters can be compared like for like.\n\n")
    text = intro + tables(r)
    print(text)
    if a.write_docs:
        write_docs(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
