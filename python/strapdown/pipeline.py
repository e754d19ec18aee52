"""One run of the pipeline on a log: the settings a user gives (frame, reference field or
place, magnetometer calibration, noise file, TRIAD variant, precision), turned into the
filters' inputs and parameters, and the evaluation of every filter and baseline on a log
with a reference orientation. `strapdown estimate`, `evaluate` and `hil` and the
benchmarks all go through these functions, so they choose the same field and parameters.

    s = Setup(lat=52.5, lon=13.4)            # or Setup(mag_ref=[N, E, D]), Setup()
    inp, info, params = inputs(rec, s)       # for strapdown.attitude.run
    res, err, info = evaluate_trial(rec, s)  # BROAD metrics of filters and baselines
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import Fix, InputError


@dataclass
class Setup:
    """What a run is set up from; every field is optional.

    frame: "ned" or "enu" (None: the log's own, else NED). The reference field comes
    from mag_ref (N, E, D, any unit), else from lat/lon (deg; alt km, date, model) through
    the geomagnetic model, else from the log's header, else from its first second (heading
    from magnetic north). mag_cal: a calibration from `magcal` (dict, MagCal or path).
    noise: a noise file from `allan` (path or dict): the filters' covariances."""
    frame: str | None = None
    mag_ref: object = None
    lat: float | None = None
    lon: float | None = None
    alt: float = 0.0
    date: object = None
    model: str = "auto"
    mag_cal: object = None
    noise: object = None
    triad: str = "balanced"
    precision: str = "float64"
    gyro_start: str = "triad"


def reference_choice(setup: Setup, rec=None):
    """(field N E D, where it came from); (None, ...) when the filters are to take it
    from the first second of data."""
    if setup.mag_ref is not None:
        return np.asarray(setup.mag_ref, float), "given"
    if setup.lat is not None or setup.lon is not None:
        if setup.lat is None or setup.lon is None:
            raise InputError("a place needs both lat and lon",
                             Fix("lon" if setup.lon is None else "lat", "DEG"))
        from .calibration.field import model_name, reference_field
        f = reference_field(setup.lat, setup.lon, setup.alt, setup.date, model=setup.model)
        return f.ned_uT, f"{model_name(f.model)} at the given place and date"
    if rec is not None and rec.meta.get("mag_ref_ned") is not None:
        return np.array(rec.meta["mag_ref_ned"], float), "from the log header"
    return None, "from the first second: heading from magnetic north"


def mag_calibrator(setup: Setup):
    """mag -> calibrated mag (the identity without a calibration); the file is read once."""
    if setup.mag_cal is None:
        return lambda mag: mag
    from .calibration import magcal
    cal = magcal.load(setup.mag_cal) if not isinstance(setup.mag_cal, (dict, magcal.MagCal)) \
        else setup.mag_cal
    return lambda mag: magcal.apply(cal, mag)


def inputs(rec, setup: Setup, calibrate=None, has_mag=None):
    """(prepared inputs, info, per-filter parameters) for strapdown.attitude.run.
    rec: a Recording (for a streamed log, its first block: has_mag then says whether the
    whole log has a magnetometer row); calibrate: a mag_calibrator already made (the
    streamed log applies it itself: pass the identity). info says the frame, the reference
    field and its source ("mag_ref_source"), and the noise parameters when given."""
    from . import attitude
    from .io._checks import frame_hint
    mag = (calibrate or mag_calibrator(setup))(rec.mag)
    frame = setup.frame or rec.frame or "ned"
    hint = frame_hint(rec.t, rec.acc, frame)
    if hint is not None and hint not in rec.meta.setdefault("warnings", []):
        rec.meta["warnings"].append(hint)
    mag_ref, ref_src = reference_choice(setup, rec)
    inp, info = attitude.prepare(rec.gyr, rec.acc, mag, t=rec.t, frame=frame, mag_ref=mag_ref,
                                 precision=setup.precision, triad=setup.triad, has_mag=has_mag)
    info["mag_ref_source"] = ref_src
    if setup.gyro_start not in ("triad", "zero"):
        raise InputError(f"gyro_start must be triad or zero, not {setup.gyro_start!r}")
    params = {"gyro": {"q0": "zero" if setup.gyro_start == "zero" else None}}
    if setup.noise is not None:
        from .analysis.noise import filter_params_for, load_noise
        noise = setup.noise if isinstance(setup.noise, dict) else load_noise(setup.noise)
        p = filter_params_for(noise, inp, mag, rec.rate, frame)
        params.update({"ekf": p, "ekf_rw": p, "mekf": p})
        info["noise_params"] = p
    return inp, info, params


def estimate_all(rec, setup: Setup | None = None, filters=None, baselines=None,
                 params=None) -> tuple[dict, dict]:
    """({method: q}, info) of every requested Strapdown filter (default: all) and baseline
    (default: every installed one) on one Recording. params: per-filter parameters on top
    of the setup's. A baseline takes no reference field: when one is given (not taken from
    the data) its heading is turned to true north like the filters'."""
    from . import attitude
    from .analysis import evaluate as ev
    setup = setup or Setup()
    if setup.frame:
        rec.frame = setup.frame
    calibrate = mag_calibrator(setup)
    inp, info, p = inputs(rec, setup, calibrate=calibrate)
    for name, extra in (params or {}).items():
        p[name] = {**p.get(name, {}), **extra}
    names = list(filters) if filters else list(attitude.FILTERS)
    qs = {k: r.q for k, r in attitude.run(inp, names, p).items()}
    base = ev.check_baselines(baselines)
    given_ref = None if "mag_ref_from_data" in info or not inp.has_mag else info["mag_ref_ned"]
    brec = rec
    if setup.mag_cal is not None:
        brec = rec.slice(slice(None))
        brec.mag = calibrate(rec.mag)
    for b in base:
        qs[b] = ev.run_baseline(b, brec, given_ref)
    return qs, info


def evaluate_trial(rec, setup: Setup | None = None, filters=None, baselines=None,
                   params=None) -> tuple[dict, dict, dict]:
    """(method -> BROAD metrics, method -> per-sample total error deg, info) on one
    Recording with a reference quaternion."""
    from .analysis import evaluate as ev
    ev.require_truth(rec)
    qs, info = estimate_all(rec, setup, filters, baselines, params)
    res, err = ev.score(rec, qs)
    return res, err, info


def evaluate(recordings, setup: Setup | None = None, filters=None, baselines=None,
             params=None, keep_errors: bool = False):
    """recordings: iterable of (name, Recording). Means are over trials (BROAD's averaging)."""
    from .analysis import evaluate as ev
    out = ev.Evaluation()
    for name, rec in recordings:
        res, err, _ = evaluate_trial(rec, setup, filters, baselines, params)
        ev.add_trial(out, name, res, err if keep_errors else None)
    return ev.finish(out)
