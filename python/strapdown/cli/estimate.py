"""`strapdown estimate IN -o out.csv`: run the filters on a log, in chunks (a CSV
log of any length in bounded memory; other formats are loaded whole)."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .inputs import add_input_options, input_kwargs
from .. import attitude
from ..attitude.stream import Stream
from ..errors import InputError
from ..io.atomic import atomic_write
from ..io.estimates import EstimatesWriter
from ..io.logstream import open_log
from .messages import render
from .common import add_attitude_options, setup_from_args
from ..pipeline import inputs, mag_calibrator
from ..quat import euler_deg


DEFAULT_FILTER = "mekf"
PLOT_POINTS = 200_000  # samples kept for --plot (every k-th): the figure's memory is bounded


def add_parser(sub) -> None:
    p = sub.add_parser("estimate", help="estimate attitude from an IMU log",
                       description="Runs TRIAD, gyro kinematics and the Kalman filters on a log "
                       "(canonical CSV, unit-labelled CSV, BROAD .mat/.hdf5, ROS bag, recorder log). "
                       "A log without magnetometer columns is 6-axis: tilt from gravity, heading "
                       "from the gyro only. A CSV log is read and filtered in chunks (any length "
                       "in bounded memory, the results of one pass over the whole log); .mat "
                       "and bags are loaded whole.")
    p.add_argument("input", help="input file")
    p.add_argument("-o", "--output", required=True, help="output CSV")
    p.add_argument("--filter", action="append", dest="filters", metavar="F",
                   help=f"filter to run (repeatable; default {DEFAULT_FILTER}, the recommended one; "
                   f"'all': every one of {', '.join(attitude.FILTERS)})")
    p.add_argument("--plot", metavar="PNG", help="roll/pitch/yaw figure (paper Fig. 3 and 4; "
                   f"a log longer than {PLOT_POINTS:,} samples is drawn from every k-th)")
    add_input_options(p)
    add_attitude_options(p)
    p.set_defaults(func=run)


class _Progress:
    """A bar on a terminal (rich, on stderr) for a log of more than a few chunks;
    else, once a run takes longer than EVERY seconds, a plain line that often."""

    EVERY = 10.0  # s

    def __init__(self, name: str, total: int | None, chunk: int):
        self.total, self.done, self.bar = total, 0, None
        self.name, self.t0 = name, time.monotonic()
        self.next = self.t0 + self.EVERY
        if (total is None or total > 4 * chunk) and sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
            self.bar = Progress(TextColumn("estimate {task.description}"), BarColumn(),
                                TextColumn("{task.completed:,.0f} rows"), TimeRemainingColumn(),
                                transient=True, console=Console(stderr=True))
            self.bar.start()
            self.task = self.bar.add_task(name, total=total)

    def add(self, rows: int) -> None:
        self.done += rows
        if self.bar is not None:
            self.bar.update(self.task, advance=rows)
            return
        now = time.monotonic()
        if now >= self.next:
            share = f", about {min(self.done / self.total, 1):.0%}" if self.total else ""
            print(f"estimate {self.name}: {self.done:,} rows{share} ({now - self.t0:.0f} s)",
                  file=sys.stderr, flush=True)
            self.next = now + self.EVERY

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()


class _PlotKeep:
    """Every k-th sample's time and Euler angles (k from the log's estimated length)."""

    def __init__(self, total: int | None):
        self.k = max(1, -(-(total or 0) // PLOT_POINTS))
        self.t, self.euler, self.truth, self.i = [], {}, [], 0

    def add(self, t, results, q_ref) -> None:
        sel = np.arange((-self.i) % self.k, len(t), self.k)
        self.i += len(t)
        self.t.append(np.asarray(t)[sel])
        for name, r in results.items():
            self.euler.setdefault(name, []).append(euler_deg(r.q[sel]))
        if q_ref is not None:
            self.truth.append(euler_deg(q_ref[sel]))


def run(args: argparse.Namespace) -> int:
    filters = args.filters or [DEFAULT_FILTER]
    unknown = [f for f in filters if f != "all" and f not in attitude.FILTERS]
    if unknown:  # before the input is read: a typo costs no wait
        raise InputError(f"unknown filter {unknown[0]!r} (known: {', '.join(attitude.FILTERS)}, all)")
    names = list(attitude.FILTERS) if "all" in filters else filters
    log = open_log(args.input, **input_kwargs(args), require_mag=False)
    setup = setup_from_args(args)
    calibrate = mag_calibrator(setup)
    stream = Stream(names)
    counts = {name: np.zeros(8, np.int64) for name in names}
    keep = _PlotKeep(log.total) if args.plot else None
    progress = _Progress(log.src, log.total, log.chunk)
    info = {}
    try:
        with atomic_write(args.output, newline="") as fh:
            out = EstimatesWriter(fh)
            for t, gyr, acc, mag, q_ref in log.chunks():
                progress.add(len(t))
                if log.failed:
                    continue  # read on: the error counts every bad row, as the whole-file check
                mag = calibrate(mag)
                if stream.base is None:  # the first block: reference field, frame, parameters
                    # (--noise's rate and field strength: the first block's)
                    first = log.block_recording(t, gyr, acc, mag, q_ref)
                    # 6D or not is the whole log's property: a magnetometer may start late
                    has_mag = True if np.isfinite(mag).all(axis=1).any() else log.any_mag()
                    inp, info, params = inputs(first, setup, calibrate=lambda m: m,
                                                        has_mag=has_mag)
                    stream.params, t_first = params, t[0]
                    stream.begin(inp, t_first, info)
                    results = stream.push(t, gyr, acc, mag, inp)
                else:
                    results = stream.push(t, gyr, acc, mag)
                out.write(t, results)
                for name, r in results.items():
                    counts[name] += np.unpackbits(r.flags[:, None], axis=1, bitorder="little").sum(0, dtype=np.int64)
                if keep is not None:
                    keep.add(t, results, q_ref)
            log.close()
    finally:
        progress.stop()
    print(log.summary())
    has_mag = stream.base.has_mag
    print(f"{log.rows} samples, {len(names)} filter(s) -> {args.output}")
    if has_mag:
        ref = info["mag_ref_ned"]
        print(f"frame {info['frame'].upper()}, reference field N E D = "
              f"{ref[0]:.4g} {ref[1]:.4g} {ref[2]:.4g} uT ({info['mag_ref_source']})")
    else:
        print(f"frame {info['frame'].upper()}, no magnetometer: tilt from gravity, heading "
              "from the gyro only (yaw 0 at the start)")
    bit = {k: int(v).bit_length() - 1 for k, v in attitude.FLAGS.items()}
    for name in names:
        c = counts[name]
        found = [(int(c[bit[k]]), what) for k, what in (
            ("no_meas", "prediction-only"), ("not_init", "before initialisation"),
            ("bad_gyro", "gyro unusable (attitude held)"))]
        if c[bit["no_mag"]] and has_mag:
            found.append((int(c[bit["no_mag"]]), "without the magnetometer (tilt only)"))
        extra = "".join(f", {n} {what}" for n, what in found if n)
        print(f"  {name:8s} ok{extra}")
    for g in log.meta.get("warnings", []):
        print(f"warning: {render(g)}")
    if args.plot:
        from ..plots import attitude_figure
        cat = lambda parts: np.concatenate(parts) if parts else None  # noqa: E731
        ref = info["mag_ref_ned"] if has_mag else None
        written = attitude_figure(
            cat(keep.t) - t_first, {k: cat(v) for k, v in keep.euler.items()}, args.plot,
            truth_deg=cat(keep.truth), title=f"Attitude estimation: {log.meta.get('source', args.input)}",
            frame=info["frame"],
            reference=(f"field N E D {ref[0]:.3g}, {ref[1]:.3g}, {ref[2]:.3g} uT "
                       f"({info['mag_ref_source']})")
            if ref is not None else "no magnetometer: heading from the gyro")
        print(f"figure -> {written}")
    return 0
