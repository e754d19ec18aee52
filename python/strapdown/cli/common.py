"""Options and output shared by the commands that run the filters."""
from __future__ import annotations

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


def setup_from_args(args):
    """The pipeline's Setup from the options above (hil has no place options)."""
    from ..pipeline import Setup
    return Setup(frame=getattr(args, "frame", None), mag_ref=getattr(args, "mag_ref", None),
                 lat=getattr(args, "lat", None), lon=getattr(args, "lon", None),
                 alt=getattr(args, "alt", 0.0), date=getattr(args, "date", None),
                 model=getattr(args, "model", "auto"), mag_cal=getattr(args, "mag_cal", None),
                 noise=getattr(args, "noise", None), triad=getattr(args, "triad", "balanced"),
                 precision=getattr(args, "precision", "float64"),
                 gyro_start=getattr(args, "gyro_start", "triad"))
