"""Reading IMU logs: one entry point, `load(path)`, for every supported format,
(the command-line options for it are in strapdown.cli.inputs).

    rec = strapdown.io.load("trial.mat")          # BROAD .mat / .hdf5
    rec = strapdown.io.load("sensor_data.csv")    # units from the header
    rec = strapdown.io.load("log.bag", topic=["/imu/data", "/imu/mag"])

The result is a `strapdown.recording.Recording` in SI units (s, rad/s, m/s^2,
uT). Bad input raises `strapdown.errors.InputError` with one clear line.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..recording import Recording, write_csv
from ._checks import find_gaps, summary

__all__ = ["load", "summary", "find_gaps", "write_csv", "Recording", "FORMATS"]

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


# the keywords of load() each format takes (beyond the three units, which all take)
_UNITS = ("gyr_unit", "acc_unit", "mag_unit")
FORMAT_KEYWORDS = {"csv": ("columns", *_UNITS, "t_unit", "rate", "frame", "require_mag"),
                   "broad": (*_UNITS, "require_mag"),
                   "bag": ("topic", *_UNITS, "require_mag")}
_WHERE = {"columns": "CSV files", "t_unit": "CSV files", "rate": "CSV files without a time column",
          "frame": "CSV files (BROAD is ENU; a bag's frame is its own)", "topic": "ROS bags"}


def check_load_args(path: Path, given: dict) -> str:
    """The checks of load()'s keywords (given: name -> value) before any reading; returns
    the format. A keyword no format takes is an error listing the valid ones; one of
    another format (given, not None) says which files it applies to."""
    if not path.exists():
        raise InputError(f"{path}: no such file")
    fmt = detect_format(path)
    rate = given.get("rate")
    known = {k for ks in FORMAT_KEYWORDS.values() for k in ks}
    unknown = sorted(k for k in given if k not in known)
    if unknown:
        raise InputError(f"load: unknown keyword{'s' * (len(unknown) > 1)} {', '.join(unknown)} "
                         f"(valid: {', '.join(sorted(known))})")
    for k, v in given.items():
        if v is not None and k not in FORMAT_KEYWORDS[fmt]:
            raise InputError(f"{k} applies to {_WHERE[k]} only, not to {path.name}")
    if rate is not None and not (isinstance(rate, (int, float)) and 0 < rate < float("inf")):
        raise InputError(f"rate must be a positive number of Hz, got {rate}")
    return fmt


def load(path, columns=None, gyr_unit=None, acc_unit=None, mag_unit=None, **kw) -> Recording:
    """Reads any supported log into a Recording.

    columns: CSV column map, 'gyr_x=gx,acc_x=3,...' or a list in canonical order.
    gyr_unit rad/s|deg/s, acc_unit m/s2|g, mag_unit uT|nT|G: override the units in
    the file's header (CSV default: from the header, else SI).
    Other keywords: t_unit (CSV), rate (CSV without a time column), frame ('ned'|
    'enu', CSV), topic (bags: str or list), require_mag (default True). A keyword the
    file's format does not take is an InputError (FORMAT_KEYWORDS).
    """
    path = Path(path)
    fmt = check_load_args(path, {"columns": columns, **kw})
    opts = dict(gyr_unit=gyr_unit, acc_unit=acc_unit, mag_unit=mag_unit, **kw)
    if fmt == "csv":
        from .csvfile import read_csv
        return read_csv(path, columns=columns, **opts)
    if fmt == "broad":
        from .broad import read_broad
        opts.pop("require_mag", None)  # a BROAD trial always has its magnetometer
        return read_broad(path, **opts)
    from .bag import read_bag
    return read_bag(path, **opts)
