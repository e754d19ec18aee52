"""`strapdown estimate IN -o out.csv`: run the filters on a log."""
from __future__ import annotations

import argparse

import numpy as np

from .inputs import add_input_options, load_from_args
from .. import attitude, io
from ..errors import InputError
from .messages import render
from .common import add_attitude_options, attitude_inputs, write_estimates


DEFAULT_FILTER = "mekf"


def add_parser(sub) -> None:
    p = sub.add_parser("estimate", help="estimate attitude from an IMU log",
                       description="Runs TRIAD, gyro kinematics and the Kalman filters on a log "
                       "(canonical CSV, unit-labelled CSV, BROAD .mat/.hdf5, ROS bag, recorder log). "
                       "A log without magnetometer columns is 6-axis: tilt from gravity, heading "
                       "from the gyro only.")
    p.add_argument("input", help="input file")
    p.add_argument("-o", "--output", required=True, help="output CSV")
    p.add_argument("--filter", action="append", dest="filters", metavar="F",
                   help=f"filter to run (repeatable; default {DEFAULT_FILTER}, the recommended one; "
                   f"'all': every one of {', '.join(attitude.FILTERS)})")
    p.add_argument("--plot", metavar="PNG", help="roll/pitch/yaw figure (paper Fig. 3 and 4)")
    add_input_options(p)
    add_attitude_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    filters = args.filters or [DEFAULT_FILTER]
    unknown = [f for f in filters if f != "all" and f not in attitude.FILTERS]
    if unknown:  # before the input is read: a typo costs no wait
        raise InputError(f"unknown filter {unknown[0]!r} (known: {', '.join(attitude.FILTERS)}, all)")
    rec = load_from_args(args.input, args, require_mag=False)
    print(io.summary(rec))
    inp, info, params = attitude_inputs(rec, args)
    results = attitude.run(inp, None if "all" in filters else filters, params)
    write_estimates(args.output, rec.t, results)
    n = len(rec)
    print(f"{n} samples, {len(results)} filter(s) -> {args.output}")
    if inp.has_mag:
        ref = info["mag_ref_ned"]
        print(f"frame {info['frame'].upper()}, reference field N E D = "
              f"{ref[0]:.4g} {ref[1]:.4g} {ref[2]:.4g} uT ({info['mag_ref_source']})")
    else:
        print(f"frame {info['frame'].upper()}, no magnetometer: tilt from gravity, heading "
              "from the gyro only (yaw 0 at the start)")
    flags = attitude.FLAGS
    for name, r in results.items():
        counts = [(int(np.count_nonzero(r.flags & flags[k])), what) for k, what in (
            ("no_meas", "prediction-only"), ("not_init", "before initialisation"),
            ("bad_gyro", "gyro unusable (attitude held)"))]
        no_mag = int(np.count_nonzero(r.flags & flags["no_mag"]))
        if no_mag and inp.has_mag:
            counts.append((no_mag, "without the magnetometer (tilt only)"))
        extra = "".join(f", {c} {what}" for c, what in counts if c)
        print(f"  {name:8s} ok{extra}")
    for g in rec.meta.get("warnings", []):
        print(f"warning: {render(g)}")
    if args.plot:
        from ..plots import attitude_figure
        truth = None
        if rec.q_ref is not None:
            truth = np.degrees(attitude.core.core().quat_to_euler(np.ascontiguousarray(rec.q_ref)))
        ref = info["mag_ref_ned"] if inp.has_mag else None
        written = attitude_figure(
            rec.t - rec.t[0], {k: r.euler_deg for k, r in results.items()}, args.plot,
            truth_deg=truth, title=f"Attitude estimation: {rec.meta.get('source', args.input)}",
            frame=info["frame"],
            reference=(f"field N E D {ref[0]:.3g}, {ref[1]:.3g}, {ref[2]:.3g} uT "
                       f"({info['mag_ref_source']})")
            if ref is not None else "no magnetometer: heading from the gyro")
        print(f"figure -> {written}")
    if not len(results):
        raise InputError("no filter ran")
    return 0
