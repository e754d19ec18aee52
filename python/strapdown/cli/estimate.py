"""`strapdown estimate IN -o out.csv`: run the filters on a log."""
from __future__ import annotations

import argparse

import numpy as np

from .. import attitude, io
from ..errors import InputError
from .common import add_attitude_options, attitude_inputs, write_estimates


def add_parser(sub) -> None:
    p = sub.add_parser("estimate", help="estimate attitude from an IMU log",
                       description="Runs TRIAD, gyro kinematics and the Kalman filters on a log "
                       "(canonical CSV, unit-labelled CSV, BROAD .mat/.hdf5, ROS bag, recorder log).")
    p.add_argument("input", help="input file")
    p.add_argument("-o", "--output", required=True, help="output CSV")
    p.add_argument("--filter", action="append", dest="filters", metavar="F",
                   help=f"filter to run (repeatable; default all: {', '.join(attitude.FILTERS)})")
    p.add_argument("--plot", metavar="PNG", help="roll/pitch/yaw figure (paper Fig. 3 and 4)")
    io.add_input_options(p)
    add_attitude_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rec = io.load_from_args(args.input, args)
    print(io.summary(rec))
    inp, info, params = attitude_inputs(rec, args)
    results = attitude.run(inp, args.filters, params)
    write_estimates(args.output, rec.t, results)
    n = len(rec)
    print(f"{n} samples, {len(results)} filter(s) -> {args.output}")
    ref = info["mag_ref_ned"]
    src = "from the first second" if "mag_ref_from_data" in info else "given"
    print(f"frame {info['frame'].upper()}, reference field N E D = "
          f"{ref[0]:.4g} {ref[1]:.4g} {ref[2]:.4g} ({src})")
    for name, r in results.items():
        no_meas = int(np.count_nonzero(r.flags & 0x01))
        no_init = int(np.count_nonzero(r.flags & 0x02))
        extra = f", {no_meas} prediction-only" if no_meas else ""
        extra += f", {no_init} before initialisation" if no_init else ""
        print(f"  {name:8s} ok{extra}")
    for g in rec.meta.get("warnings", []):
        print(f"warning: {g}")
    if args.plot:
        from ..plots import attitude_figure
        truth = None
        if rec.q_ref is not None:
            truth = np.degrees(attitude.core.core().quat_to_euler(np.ascontiguousarray(rec.q_ref)))
        attitude_figure(rec.t - rec.t[0], {k: r.euler_deg for k, r in results.items()}, args.plot,
                        truth_deg=truth)
        print(f"figure -> {args.plot}")
    if not len(results):
        raise InputError("no filter ran")
    return 0
