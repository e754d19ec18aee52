"""Options and output shared by the commands that run the filters."""
from __future__ import annotations

import numpy as np

from .. import attitude
from ..errors import InputError
from ..io.estimates import write_estimates  # noqa: F401  (the commands' writer)


def add_attitude_options(p) -> None:
    p.add_argument("--frame", choices=["ned", "enu"], default=None,
                   help="navigation frame (default: NED, or the data's own, ENU for BROAD)")
    p.add_argument("--mag-ref", nargs=3, type=float, metavar=("N", "E", "D"),
                   help="reference magnetic field north, east, down (any unit)")
    p.add_argument("--lat", type=float, help="latitude (deg) for the geomagnetic model")
    p.add_argument("--lon", type=float, help="longitude (deg)")
    p.add_argument("--alt", type=float, default=0.0, help="altitude (km), default 0")
    p.add_argument("--date", help="date YYYY-MM-DD for the geomagnetic model (default today)")
    p.add_argument("--model", choices=["auto", "wmm", "igrf"], default="auto",
                   help="geomagnetic model (auto: WMM2025 inside 2025-2030, else IGRF-14)")
    p.add_argument("--mag-cal", metavar="JSON", help="magnetometer calibration from `strapdown magcal`")
    p.add_argument("--noise", metavar="JSON", help="noise parameters from `strapdown allan`")
    p.add_argument("--triad", choices=["balanced", "gravity_first"], default="balanced",
                   help="TRIAD variant for the measurement (default: the paper's balanced TRIAD3)")
    p.add_argument("--precision", choices=["float64", "float32"], default="float64",
                   help="precision of the C core: float64 (default) or float32, the board's")
    p.add_argument("--gyro-start", choices=["triad", "zero"], default="triad",
                   help="initial attitude of the gyro-only estimate: the first TRIAD (default) "
                   "or zero, as in the paper's Fig. 3")


def mag_ref_choice(args, rec=None):
    """The reference field N E D and where it came from: --mag-ref, else --lat/--lon
    (and --date) through the geomagnetic model, else the log's header; (None, ...) means
    the filters take it from the first second of data (heading from magnetic north)."""
    if args.mag_ref is not None:
        return np.array(args.mag_ref, float), "given"
    lat, lon = getattr(args, "lat", None), getattr(args, "lon", None)  # hil has no place options
    if lat is not None or lon is not None:
        if lat is None or lon is None:
            raise InputError("--lat and --lon go together")
        from ..calibration.field import model_name, reference_field
        f = reference_field(lat, lon, args.alt, args.date, model=args.model)
        return f.ned_uT, f"{model_name(f.model)} at the given place and date"
    if rec is not None and rec.meta.get("mag_ref_ned") is not None:
        return np.array(rec.meta["mag_ref_ned"], float), "from the log header"
    return None, "from the first second: heading from magnetic north"


def mag_calibrator(args):
    """mag -> calibrated mag with --mag-cal (the identity without)."""
    if not args.mag_cal:
        return lambda mag: mag
    from ..calibration import magcal
    cal = magcal.load(args.mag_cal)
    return lambda mag: magcal.apply(cal, mag)


def attitude_inputs(rec, args, calibrate=None, has_mag=None):
    """Prepared inputs, info and per-filter parameters from a Recording and CLI args
    (for a streamed log: a Recording of its first block, calibrate: mag_calibrator's,
    has_mag: whether the whole log has a magnetometer row)."""
    mag = (calibrate or mag_calibrator(args))(rec.mag)
    frame = args.frame or rec.frame or "ned"
    from ..io._checks import frame_hint
    hint = frame_hint(rec.t, rec.acc, frame)
    if hint is not None and hint not in rec.meta.setdefault("warnings", []):
        rec.meta["warnings"].append(hint)
    mag_ref, ref_src = mag_ref_choice(args, rec)
    inp, info = attitude.prepare(rec.gyr, rec.acc, mag, t=rec.t, frame=frame, mag_ref=mag_ref,
                                 precision=args.precision, triad=args.triad, has_mag=has_mag)
    info["mag_ref_source"] = ref_src
    params = {"gyro": {"q0": "zero" if getattr(args, "gyro_start", "triad") == "zero" else None}}
    if args.noise:
        from ..analysis.noise import filter_params_for, load_noise
        p = filter_params_for(load_noise(args.noise), inp, mag, rec.rate, frame)
        params.update({"ekf": p, "ekf_rw": p, "mekf": p})
        info["noise_params"] = p
    return inp, info, params
