"""`strapdown field --lat --lon [--alt KM] [--date D] [--model wmm|igrf] [--json [FILE]]`:
the geomagnetic reference field from WMM2025 (inside its validity) or IGRF-14."""
from __future__ import annotations

import json
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("field", help="geomagnetic reference field (WMM2025 / IGRF-14)",
                       description="North, east, down (nT), declination, inclination and total "
                       "intensity of the main geomagnetic field at a place and date.")
    p.add_argument("--lat", type=float, required=True, help="geodetic latitude, deg (north +)")
    p.add_argument("--lon", type=float, required=True, help="longitude, deg (east +)")
    p.add_argument("--alt", type=float, default=0.0, help="height above the WGS-84 ellipsoid, km")
    p.add_argument("--date", help="YYYY-MM-DD or decimal year (default: today)")
    p.add_argument("--model", choices=["auto", "wmm", "igrf"], default="auto",
                   help="auto (default): WMM2025 inside 2025-2030, IGRF-14 for any other date")
    p.add_argument("--allow-outside", action="store_true",
                   help="evaluate outside the model's validity period (extrapolates)")
    p.add_argument("--json", nargs="?", const="-", metavar="FILE",
                   help="print JSON (or write it to FILE)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..calibration.field import model_name, reference_field
    f = reference_field(args.lat, args.lon, args.alt, args.date, model=args.model,
                        allow_outside=args.allow_outside)
    if args.json:
        text = json.dumps(f.to_dict(), indent=2)
        if args.json == "-":
            print(text)
        else:
            from ..io.atomic import write_text
            write_text(args.json, text + "\n")
            print(f"field -> {args.json}", file=sys.stderr)
        return 0
    name = model_name(f.model)
    if args.model == "auto" and f.model == "igrf":
        print(f"field: {f.year:.3f} is outside WMM2025's 2025-2030, using IGRF-14", file=sys.stderr)
    print(f"{name} at {f.lat:.4f} deg, {f.lon:.4f} deg, {f.alt_km:g} km, {f.year:.3f}")
    print(f"  north        {f.north:10.1f} nT")
    print(f"  east         {f.east:10.1f} nT")
    print(f"  down         {f.down:10.1f} nT")
    print(f"  horizontal   {f.horizontal:10.1f} nT")
    print(f"  total        {f.total:10.1f} nT")
    print(f"  declination  {f.declination:10.2f} deg (east of true north)")
    print(f"  inclination  {f.inclination:10.2f} deg (down)")
    return 0
