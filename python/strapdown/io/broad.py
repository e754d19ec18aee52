"""BROAD trials (Laidig et al. 2021): .mat (MATLAB 5 or 7.3) and .hdf5 files
with imu_gyr [rad/s], imu_acc [m/s^2], imu_mag [uT], opt_quat (sensor -> ENU,
NaN where optical tracking was lost), movement, sampling_rate."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from . import units
from ._checks import finish

BROAD_RATE = 285.714  # Hz, when the file does not say
REQUIRED = ("imu_gyr", "imu_acc", "imu_mag")


def _as_rows(a, width: int, name: str, src: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a = np.squeeze(a) if a.ndim > 2 else a
    if a.ndim == 2 and a.shape[1] != width and a.shape[0] == width:
        a = a.T  # MATLAB 7.3 / HDF5 writers store column-major
    if a.ndim != 2 or a.shape[1] != width:
        raise InputError(f"{src}: {name} has shape {a.shape}, expected (N, {width})")
    return a


def _read_mat(path: Path) -> dict:
    import scipy.io
    try:
        return scipy.io.loadmat(path, squeeze_me=False)
    except NotImplementedError:  # v7.3 files are HDF5
        return _read_hdf5(path)
    except Exception as e:  # noqa: BLE001 - scipy raises many types on corrupt files
        raise InputError(f"{path.name}: not a readable .mat file ({type(e).__name__}: {e})")


def _read_hdf5(path: Path) -> dict:
    import h5py
    try:
        with h5py.File(path, "r") as f:
            out = {}
            def visit(name, obj):  # flatten groups: 'imu/imu_gyr' -> 'imu_gyr'
                if isinstance(obj, h5py.Dataset):
                    out.setdefault(name.split("/")[-1], obj[()])
            f.visititems(visit)
            for k, v in f.attrs.items():
                out.setdefault(k, v)
            return out
    except OSError as e:
        raise InputError(f"{path.name}: not a readable HDF5 file ({e})")


def read_broad(path: str | Path, gyr_unit=None, acc_unit=None, mag_unit=None):
    path = Path(path)
    src = path.name
    d = _read_hdf5(path) if path.suffix.lower() in (".hdf5", ".h5") else _read_mat(path)
    missing = [k for k in REQUIRED if k not in d]
    if missing:
        found = ", ".join(k for k in d if not k.startswith("__"))
        raise InputError(f"{src}: missing variable(s) {', '.join(missing)} (found: {found})")
    gyr = _as_rows(d["imu_gyr"], 3, "imu_gyr", src) * units.factor("gyr", gyr_unit)
    acc = _as_rows(d["imu_acc"], 3, "imu_acc", src) * units.factor("acc", acc_unit)
    mag = _as_rows(d["imu_mag"], 3, "imu_mag", src) * units.factor("mag", mag_unit)
    n = len(gyr)
    if n == 0:
        raise InputError(f"{src}: no samples")
    rate = float(np.asarray(d["sampling_rate"]).ravel()[0]) if "sampling_rate" in d else BROAD_RATE
    if not np.isfinite(rate) or rate <= 0:
        raise InputError(f"{src}: invalid sampling_rate {rate}")
    t = np.asarray(d["t"], float).ravel() if "t" in d else np.arange(n) / rate
    q = _as_rows(d["opt_quat"], 4, "opt_quat", src) if "opt_quat" in d else None
    mov = np.asarray(d["movement"]).ravel().astype(bool) if "movement" in d else None
    meta = {"format": "broad-" + ("hdf5" if path.suffix.lower() in (".hdf5", ".h5") else "mat"),
            "path": str(path), "rate": rate, "trial": path.stem, "warnings": [],
            "units": {"t": "s", "gyr": "rad/s", "acc": "m/s2", "mag": "uT"}}
    if "info" in d:
        info = np.asarray(d["info"]).ravel()
        if info.size:
            meta["info"] = str(info[0]) if not isinstance(info[0], bytes) else info[0].decode()
    if q is not None:
        meta["q_ref_nan_rows"] = int((~np.isfinite(q).all(axis=1)).sum())
    return finish(t, gyr, acc, mag, source=src, q_ref=q, movement=mov, frame="enu", meta=meta)
