"""The input options every command that reads a log takes, and load() with them."""
from __future__ import annotations

import argparse

from ..errors import InputError
from ..io import load
from ..io.units import ACC_UNITS, GYR_UNITS, MAG_UNITS, TIME_UNITS
from ..recording import Recording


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
    g.add_argument("--time-unit", dest="t_unit", choices=list(TIME_UNITS),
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
