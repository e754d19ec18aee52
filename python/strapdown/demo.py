"""The paper's experiment on simulated data (`strapdown demo`, `make demo`).

1. Noise characterisation (paper 4.1): a static recording of the paper's
   sensors, its Allan deviation and identified noise terms (Tables 1-2, Fig. 2).
2. Attitude (paper 4.2): the paper's test motion (level and north, yaw 90,
   pitch 45, roll 45 and back), every filter with the paper's tuning and with
   the covariances identified in step 1, errors against truth, and figures
   like Fig. 3 and 4. A second run adds a constant gyro bias, where the
   augmented filter's random-walk states pay off.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import attitude
from .analysis.evaluate import rmse
from .analysis.noise import filter_params_for
from .io.atomic import write_text
from .io.estimates import write_estimates
from .plots import attitude_figure
from .quat import euler_deg
from .recording import write_csv
from .sensors import simulate

SCENARIOS = {
    # name: (description, extra simulate() arguments)
    "paper": ("paper's motion, paper's sensors (Tables 1-2, SEN-10724)", {}),
    "gyro_bias": ("same motion with a constant gyro bias of ~0.6 deg/s per axis",
                  {"gyr_bias": [0.01, -0.01, 0.008]}),
}


def characterise(outdir: Path, seed: int, duration: str = "1h", rate: float = 50.0) -> dict:
    """Static recording -> Allan deviation -> identified noise (allan.json, allan.png)."""
    from .analysis import noise as nz
    from .analysis.allan import allan_deviation
    rec = simulate("static", rate=rate, duration=duration, seed=seed + 100)
    cols = ["gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z", "mag_x", "mag_y", "mag_z"]
    res = allan_deviation(np.hstack([rec.gyr, rec.acc, rec.mag]), rate, columns=cols)
    noise = nz.identify(res)
    noise["source"] = f"simulated static recording, {duration} at {rate:g} Hz"
    nz.save_noise(noise, outdir / "allan.json")
    nz.plot(nz.refined_intervals(res, noise), noise, outdir / "allan.png")
    write_text(outdir / "allan.txt", nz.table(noise) + "\n")
    return noise


def run_scenario(name: str, outdir: Path, seed: int = 1, rate: float = 40.0,
                 noise: dict | None = None) -> list[dict]:
    desc, extra = SCENARIOS[name]
    rec = simulate("paper", rate=rate, seed=seed, **extra)
    write_csv(rec, outdir / f"{name}_sim.csv")
    inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=rec.frame,
                              mag_ref=rec.meta["mag_ref_ned"])
    results = attitude.run(inp)
    if noise is not None:  # the paper's loop closed: covariances from the Allan analysis
        p = filter_params_for(noise, inp, rec.mag, rate, rec.frame)
        for fname in ("ekf", "ekf_rw"):
            r = attitude.run(inp, [fname], {fname: p})[fname]
            r.name = f"{fname}_allan"
            results[r.name] = r
    # the paper's Fig. 3 integrates the gyro from zero, not from TRIAD
    zero = attitude.run(inp, ["gyro"], {"gyro": {"q0": "zero"}})["gyro"]
    zero.name = "gyro_zero"
    results["gyro_zero"] = zero
    write_estimates(outdir / f"{name}_estimate.csv", rec.t, results)
    truth = euler_deg(rec.q_ref)
    attitude_figure(rec.t, {k: r.euler_deg for k, r in results.items()},
                    outdir / f"{name}_attitude.png", truth_deg=truth,
                    title=f"Attitude estimation: {desc}", frame=rec.frame,
                    reference="field " + ", ".join(f"{v:.1f}" for v in rec.meta["mag_ref_ned"])
                    + " uT NED (the simulation's)")
    rows = []
    for fname, r in results.items():
        m = rmse(r.q, rec.q_ref)
        rows.append({"scenario": name, "filter": fname, **m})
    return rows


def format_table(rows: list[dict]) -> str:
    lines = ["| scenario | filter | total RMSE [deg] | heading RMSE [deg] | inclination RMSE [deg] |",
             "|---|---|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['filter']} | {r['total_rmse_deg']:.3f} | "
                     f"{r['heading_rmse_deg']:.3f} | {r['inclination_rmse_deg']:.3f} |")
    return "\n".join(lines)


def run_demo(outdir: str | Path = "results", seed: int = 1) -> list[dict]:
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    noise = characterise(out, seed)
    rows = []
    for name in SCENARIOS:
        rows += run_scenario(name, out, seed=seed, noise=noise)
    write_text(out / "errors.json", json.dumps(rows, indent=2))
    write_text(out / "errors.md", "# Error of each filter against the simulated truth\n\n" +
                                   "\n".join(f"- `{k}`: {v[0]}" for k, v in SCENARIOS.items()) +
                                   "\n- `*_allan`: the filter with process and measurement noise "
                                   "from the Allan analysis of a static recording (allan.json)" +
                                   "\n\n" + format_table(rows) + "\n")
    return rows
