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


def check_load_args(path: Path, columns, rate) -> str:
    """The checks of load()'s arguments before any reading; returns the format."""
    if not path.exists():
        raise InputError(f"{path}: no such file")
    fmt = detect_format(path)
    if rate is not None and not (isinstance(rate, (int, float)) and 0 < rate < float("inf")):
        raise InputError(f"rate must be a positive number of Hz, got {rate}")
    if fmt != "csv" and columns is not None:
        raise InputError("columns applies to CSV files only")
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
    fmt = check_load_args(path, columns, kw.get("rate"))
    opts = dict(gyr_unit=gyr_unit, acc_unit=acc_unit, mag_unit=mag_unit, **kw)
    if fmt == "csv":
        from .csvfile import read_csv
        return read_csv(path, columns=columns, **opts)
    if fmt == "broad":
        from .broad import read_broad
        return read_broad(path, **opts)
    from .bag import read_bag
    return read_bag(path, **opts)
