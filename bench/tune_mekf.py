"""Leave-one-group-out choice of mekf's motion-model parameters on BROAD, and
the sensitivity table of docs/filters.md, computed so that no figure is
reported on the trials its parameters were chosen on.

    .venv/bin/python bench/tune_mekf.py [BROAD_DIR]

The shared trials fall into BROAD's two top-level groups, undisturbed (01 06
10 15) and disturbed (24 26 28 32). For each fold one group chooses, by grid
search, the values of GRID that minimise the mean over CONDITIONS of
mean(mekf total) / mean(VQF total) on its trials; the other group is scored
with that choice. The defaults in src/sd_mekf.c are the values both folds
choose; where they differ, docs/filters.md ("How the defaults were chosen")
says how the default was set and what it is not held out for. Every other
parameter stays at its default (drift_time included, chosen on simulation by
bench/tune_drift_time.py).
Conditions and methods: bench/bench_conditions.py."""
from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_conditions as bc  # noqa: E402

GRID = {"bias_rw": [1e-5, 1e-4], "head_rw": [0.0, 1e-2], "tilt_init": [0.1, 1.0],
        "mag_tau": [3.0, 5.0, 10.0]}
CONDITIONS = ["native", "block 50 Hz", "start 5 s into motion", "bias step 1 deg/s",
              "mag missing middle 1/3"]
GROUPS = {"undisturbed": "undisturbed", "disturbed": "disturbed"}


def score(res, names, conds=CONDITIONS):
    r = [np.mean([res[n][c]["mekf"]["total_rmse_deg"] for n in names]) /
         np.mean([res[n][c]["vqf"]["total_rmse_deg"] for n in names]) for c in conds]
    return float(np.mean(r))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("broad_dir", nargs="?", type=Path, default=bc.DEFAULT_DIR)
    a = ap.parse_args(argv)
    files = sorted(a.broad_dir.glob("*.mat"))
    groups = {g: [f.stem for f in files if g in f.stem and not (g == "disturbed" and "undisturbed" in f.stem)]
              for g in GROUPS}
    keys = list(GRID)
    configs = [dict(zip(keys, v)) for v in itertools.product(*GRID.values())]
    results = []
    for cfg in configs:
        res = bc.run(files, CONDITIONS, cfg)
        results.append((cfg, res))
        print(cfg, {g: round(score(res, n), 3) for g, n in groups.items()}, flush=True)
    print()
    for train, test in (("undisturbed", "disturbed"), ("disturbed", "undisturbed")):
        best = min(results, key=lambda cr: score(cr[1], groups[train]))
        print(f"chosen on {train}: {best[0]}  train {score(best[1], groups[train]):.3f}  "
              f"held-out {test} {score(best[1], groups[test]):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
