"""Reading IMU logs: one entry point, `load(path)`, for every supported format,
and the matching command-line options shared by every command.

    rec = strapdown.io.load("trial.mat")          # BROAD .mat / .hdf5
    rec = strapdown.io.load("sensor_data.csv")    # units from the header
    rec = strapdown.io.load("log.bag", topic=["/imu/data", "/imu/mag"])

The result is a `strapdown.recording.Recording` in SI units (s, rad/s, m/s^2,
uT). Bad input raises `strapdown.errors.InputError` with one clear line.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from ..recording import Recording, write_csv
from ._checks import find_gaps, summary
from .units import ACC_UNITS, GYR_UNITS, MAG_UNITS

__all__ = ["load", "add_input_options", "load_from_args", "summary", "find_gaps", "write_csv",
           "Recording", "FORMATS"]

FORMATS = {".csv": "csv", ".txt": "csv", ".tsv": "csv", ".mat": "broad", ".hdf5": "broad",
           ".h5": "broad", ".bag": "bag", ".db3": "bag", ".mcap": "bag"}


def detect_format(path: Path) -> str:
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return "bag"
        raise InputError(f"{path}: is a directory, not a ROS 2 bag (no metadata.yaml)")
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(f"{path.name}: unknown file type {path.suffix or '(no extension)'!r} "
                         f"(known: {', '.join(sorted(FORMATS))}, or a ROS 2 bag directory)")
    return fmt


def load(path, columns=None, gyr_unit=None, acc_unit=None, mag_unit=None, **kw) -> Recording:
    """Reads any supported log into a Recording.

    columns: CSV column map, 'gyr_x=gx,acc_x=3,...' or a list in canonical order.
    gyr_unit rad/s|deg/s, acc_unit m/s2|g, mag_unit uT|nT|G: override the units in
    the file's header (CSV default: from the header, else SI).
    Other keywords: t_unit (CSV), rate (CSV without a time column), frame ('ned'|
    'enu', CSV), topic (bags: str or list), require_mag (default True).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    fmt = detect_format(path)
    rate = kw.get("rate")
    if rate is not None and not (isinstance(rate, (int, float)) and 0 < rate < float("inf")):
        raise InputError(f"--rate must be a positive number of Hz, got {rate}")
    opts = dict(gyr_unit=gyr_unit, acc_unit=acc_unit, mag_unit=mag_unit, **kw)
    if fmt == "csv":
        from .csvfile import read_csv
        return read_csv(path, columns=columns, **opts)
    if columns is not None:
        raise InputError("--columns applies to CSV files only")
    if fmt == "broad":
        from .broad import read_broad
        return read_broad(path, **opts)
    from .bag import read_bag
    return read_bag(path, **opts)


def add_input_options(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """The input options every command takes (the positional input is the command's own)."""
    g = parser.add_argument_group("input", "how to read the log (CSV units are taken from headers "
                                  "like 'Gyroscope X (deg/s)' when present, else SI)")
    g.add_argument("--columns", metavar="MAP",
                   help="CSV columns: 'gyr_x=gx,gyr_y=gy,...' (names or 0-based indices) or 10 "
                        "names in the order t,gyr_x..z,acc_x..z,mag_x..z")
    g.add_argument("--gyr-unit", choices=list(GYR_UNITS), help="gyroscope unit in the file")
    g.add_argument("--acc-unit", choices=list(ACC_UNITS), help="accelerometer unit in the file")
    g.add_argument("--mag-unit", choices=list(MAG_UNITS), help="magnetometer unit in the file")
    g.add_argument("--time-unit", dest="t_unit", choices=["s", "ms", "us", "ns"],
                   help="time unit in the file")
    g.add_argument("--rate", type=float, metavar="HZ",
                   help="sample rate, for a CSV without a time column")
    g.add_argument("--topic", action="append", metavar="TOPIC",
                   help="bag topic(s) to read (sensor_msgs/Imu and sensor_msgs/MagneticField); "
                        "repeat for each; default: the only one of each type")
    return g


def input_kwargs(args: argparse.Namespace) -> dict:
    # --frame is the attitude options' (cli/common.py); a CSV states its own with '# frame: enu'
    keys = ("columns", "gyr_unit", "acc_unit", "mag_unit", "t_unit", "rate", "topic")
    return {k: getattr(args, k) for k in keys if getattr(args, k, None) is not None}


def load_from_args(args, path=None, **kw) -> Recording:
    """load() with the options of add_input_options. `path` defaults to args.input.
    Either order is accepted: load_from_args(args, path) or load_from_args(path, args)."""
    if not isinstance(args, argparse.Namespace) and isinstance(path, argparse.Namespace):
        args, path = path, args
    if path is None:
        path = getattr(args, "input", None)
        if isinstance(path, list):
            path = path[0] if path else None
    if path is None:
        raise InputError("no input file given")
    return load(path, **{**input_kwargs(args), **kw})
