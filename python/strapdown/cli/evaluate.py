"""`strapdown evaluate TRIAL... [--filter F]... [--json out.json] [--plot errors.png]`:
BROAD accuracy metrics of the filters, and of vqf / imufusion when installed,
on any logs with a reference quaternion (a directory means every trial in it)."""
from __future__ import annotations

import sys
from pathlib import Path

from .inputs import add_input_options, load_from_args
from .. import attitude
from ..errors import InputError
from ..io.jsonfile import write_json
from .messages import render
from .common import add_attitude_options, setup_from_args

TRIAL_SUFFIXES = (".mat", ".hdf5", ".h5")


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="accuracy against a reference orientation (BROAD metrics)",
                       description="RMSE of total, heading and inclination error (Laidig et al. 2021) "
                       "over the movement samples, per trial and averaged.")
    p.add_argument("trials", nargs="+", metavar="TRIAL",
                   help="logs with a reference quaternion (BROAD .mat/.hdf5, CSV with q_w..q_z), "
                        "or directories of BROAD trials")
    p.add_argument("--filter", action="append", dest="filters", metavar="F",
                   help=f"Strapdown filter (repeatable; default all: {', '.join(attitude.FILTERS)})")
    p.add_argument("--baseline", action="append", dest="baselines", metavar="B",
                   help="baseline library (repeatable; default every installed one of vqf, imufusion)")
    p.add_argument("--no-baselines", action="store_true", help="run only Strapdown's filters")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON")
    p.add_argument("--plot", metavar="PNG", help="figure of the RMSE per trial and method")
    add_input_options(p)
    add_attitude_options(p)
    p.set_defaults(func=run)


def expand(paths) -> list[Path]:
    out = []
    for s in paths:
        p = Path(s)
        if p.is_dir() and not (p / "metadata.yaml").exists():
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in TRIAL_SUFFIXES)
            if not found:
                raise InputError(f"{p}: no .mat/.hdf5 trials in this directory")
            out += found
        else:
            out.append(p)
    return out


def run(args) -> int:
    from ..analysis import evaluate as ev_mod
    from ..pipeline import evaluate_trial
    given = [] if args.no_baselines else args.baselines  # None: every installed one
    baselines = ev_mod.check_baselines(given)  # before any input is read
    if given is None:
        absent = [b for b in ev_mod.BASELINES if b not in baselines]
        if absent:  # said, not silently dropped
            print(f"strapdown evaluate: baseline(s) not installed, not compared: {', '.join(absent)} "
                  f"(pip install {' '.join(absent)}; --no-baselines to silence)", file=sys.stderr)
    setup = setup_from_args(args)
    ev = ev_mod.Evaluation()
    six_d = []  # trials without a magnetometer
    for path in expand(args.trials):
        rec = load_from_args(args, path, require_mag=False)
        ev_mod.require_truth(rec)
        res, err, info = evaluate_trial(rec, setup, args.filters, baselines)
        for w in rec.meta.get("warnings", []):
            print(f"strapdown evaluate: {Path(path).name}: warning: {render(w)}", file=sys.stderr)
        if info.get("heading") == "gyro only":
            six_d.append(Path(path).stem)
            print(f"strapdown evaluate: {Path(path).name}: no magnetometer: heading is gyro-only "
                  "(from yaw 0 at the start, baselines 6D); compare inclination", file=sys.stderr)
        else:
            ref = info["mag_ref_ned"]
            print(f"strapdown evaluate: {Path(path).name}: frame {info['frame'].upper()}, reference "
                  f"field N E D = {ref[0]:.4g} {ref[1]:.4g} {ref[2]:.4g} uT "
                  f"({info['mag_ref_source']})", file=sys.stderr)
        name = Path(path).stem
        ev_mod.add_trial(ev, name, res, err if args.plot else None)
        ev.trial_groups[name] = ev_mod.broad_groups(path)
        print(f"{name}: " + "  ".join(f"{m} {r['total_rmse_deg']:.2f}" for m, r in res.items()))
    ev_mod.finish(ev)
    ev.meta = {"baselines": baselines, "precision": args.precision,
               "versions": _versions(baselines)}
    if six_d:
        ev.meta["heading_gyro_only"] = six_d
    print()
    print(table(ev))
    if six_d:
        print(f"\n{len(six_d)} trial(s) without a magnetometer: heading is gyro-only there "
              "(the heading and total figures include its arbitrary start)")
    if args.json:
        write_json(args.json, ev.to_dict())
        print(f"results -> {args.json}")
    if args.plot:
        plot(ev, args.plot)
        print(f"figure -> {args.plot}")
    return 0


def _versions(baselines) -> dict:
    from importlib.metadata import PackageNotFoundError, version
    out = {}
    for b in ["strapdown", *baselines]:
        try:
            out[b] = version(b)
        except PackageNotFoundError:
            pass
    return out


def table(ev) -> str:
    """Total RMSE per trial and method, then the mean total/heading/inclination."""
    ms = ev.methods
    w = max(12, *(len(t) for t in ev.trials))
    lines = ["total RMSE (deg)", f"{'trial':{w}s} " + " ".join(f"{m:>9s}" for m in ms)]
    for t, res in ev.trials.items():
        lines.append(f"{t:{w}s} " + " ".join(
            f"{res[m]['total_rmse_deg']:9.2f}" if m in res else f"{'-':>9s}" for m in ms))
    lines.append("")
    lines.append(f"mean over {len(ev.trials)} trial(s) (deg)")
    lines.append(f"{'metric':{w}s} " + " ".join(f"{m:>9s}" for m in ms))
    for k in ("total", "heading", "inclination"):
        lines.append(f"{k:{w}s} " + " ".join(f"{ev.mean[m][f'{k}_rmse_deg']:9.2f}" for m in ms))
    if ev.groups:
        lines.append("")
        lines.append("mean total RMSE per BROAD group (deg)")
        lines.append(f"{'group (trials)':{w}s} " + " ".join(f"{m:>9s}" for m in ms))
        for g, res in ev.groups.items():
            label = f"{g} ({next(iter(res.values()))['trials']})"
            lines.append(f"{label:{w}s} " + " ".join(f"{res[m]['total_rmse_deg']:9.2f}" for m in ms))
    return "\n".join(lines)


def plot(ev, path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    ms, trials = ev.methods, list(ev.trials)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [3, 1]})
    x = np.arange(len(trials))
    bw = 0.8 / len(ms)
    for i, m in enumerate(ms):
        axes[0].bar(x + (i - (len(ms) - 1) / 2) * bw,
                    [ev.trials[t].get(m, {}).get("total_rmse_deg", np.nan) for t in trials], bw, label=m)
    axes[0].set_xticks(x, [t.replace("_", " ")[:28] for t in trials], rotation=30, ha="right", fontsize=8)
    axes[0].set_ylabel("total RMSE (deg)")
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8, ncol=2)
    axes[0].set_title("per trial")
    k = np.arange(3)
    for i, m in enumerate(ms):
        axes[1].bar(k + (i - (len(ms) - 1) / 2) * bw,
                    [ev.mean[m][f"{n}_rmse_deg"] for n in ("total", "heading", "inclination")], bw)
    axes[1].set_xticks(k, ["total", "heading", "incl."])
    axes[1].set_yscale("log")
    axes[1].set_title(f"mean over {len(trials)} trials")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
