"""Geomagnetic reference field (paper §3: TRIAD's second reference vector) from
the maintained models: WMM2025 through pygeomag, IGRF-14 through ppigrf.

Components are geodetic north, east, down in nT (the NED reference of
docs/conventions.md); declination is east of true north, inclination positive
down, both in degrees.
"""
from __future__ import annotations

import datetime as _dt
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import Fix, InputError

MODELS = ("auto", "wmm", "igrf")
WMM_VALID = (2025.0, 2030.0)    # WMM2025 lifespan
IGRF_VALID = (1900.0, 2030.0)   # IGRF-14: definitive/provisional to 2025, forecast to 2030


@dataclass(frozen=True)
class Field:
    north: float        # nT
    east: float         # nT
    down: float         # nT
    declination: float  # deg, east of true north
    inclination: float  # deg, positive down
    total: float        # nT
    horizontal: float   # nT
    model: str
    year: float         # decimal year evaluated
    lat: float
    lon: float
    alt_km: float

    @property
    def ned_nT(self) -> np.ndarray:
        return np.array([self.north, self.east, self.down])

    @property
    def ned_uT(self) -> np.ndarray:
        """NED vector in uT, the internal magnetometer unit."""
        return self.ned_nT * 1e-3

    def enu_uT(self) -> np.ndarray:
        return np.array([self.east, self.north, -self.down]) * 1e-3

    def to_dict(self) -> dict:
        return asdict(self)


def decimal_year(date) -> float:
    """date: None (today, UTC), 'YYYY-MM-DD', datetime.date/datetime, or a decimal year."""
    if date is None:
        date = _dt.datetime.now(_dt.timezone.utc).replace(tzinfo=None)
    if isinstance(date, (int, float, np.floating)) and not isinstance(date, bool):
        return float(date)
    if isinstance(date, str):
        try:
            date = _dt.datetime.fromisoformat(date.strip())
        except ValueError:
            try:
                return float(date)
            except ValueError:
                raise InputError(f"bad date {date!r}: use YYYY-MM-DD or a decimal year like 2026.5")
    if isinstance(date, _dt.datetime):
        dt = date.replace(tzinfo=None)
    elif isinstance(date, _dt.date):
        dt = _dt.datetime(date.year, date.month, date.day)
    else:
        raise InputError(f"bad date {date!r}")
    start = _dt.datetime(dt.year, 1, 1)
    length = (_dt.datetime(dt.year + 1, 1, 1) - start).total_seconds()
    return dt.year + (dt - start).total_seconds() / length


def _year_to_datetime(year: float) -> _dt.datetime:
    y = int(np.floor(year))
    start = _dt.datetime(y, 1, 1)
    return start + (_dt.datetime(y + 1, 1, 1) - start) * (year - y)


def _check(lat, lon, alt_km, year, model, allow_outside):
    if not np.isfinite([lat, lon, alt_km]).all():
        raise InputError("latitude, longitude and altitude must be finite numbers")
    if not -90.0 <= lat <= 90.0:
        raise InputError(f"latitude {lat} is outside -90..90 deg")
    if not -1.0 <= alt_km <= 850.0:
        # the WMM's stated validity; also catches altitudes given in m instead of km
        raise InputError(f"altitude {alt_km} km is outside -1..850 km (altitude is in km)")
    lo, hi = WMM_VALID if model == "wmm" else IGRF_VALID
    if not (lo <= year <= hi) and not allow_outside:
        fix = (Fix("model", "igrf", "IGRF covers 1900-2030: use") if model == "wmm"
               and IGRF_VALID[0] <= year <= IGRF_VALID[1] else Fix("allow_outside", "", "extrapolate with"))
        raise InputError(f"date {year:.3f} is outside the {model.upper()} validity {lo:.0f}-{hi:.0f}", fix)


def choose_model(year: float) -> str:
    """'auto': the WMM inside its validity, else IGRF (which spans 1900-2030)."""
    return "wmm" if WMM_VALID[0] <= year <= WMM_VALID[1] else "igrf"


def model_name(model: str) -> str:
    return "WMM2025" if model == "wmm" else "IGRF-14"


def reference_field(lat: float, lon: float, alt_km: float = 0.0, date=None, model: str = "auto",
                    allow_outside: bool = False) -> Field:
    """Main geomagnetic field at a geodetic position (deg, deg, km above the WGS-84
    ellipsoid) and date. model: 'auto' (default: WMM2025 inside 2025-2030, IGRF-14
    for any other date; Field.model says which was used), 'wmm' (WMM2025, pygeomag)
    or 'igrf' (IGRF-14, ppigrf)."""
    model = (model or "auto").lower()
    if model not in MODELS:
        raise InputError(f"unknown field model {model!r} (auto, wmm or igrf)")
    lat, lon, alt_km = float(lat), float(lon), float(alt_km)
    lon = (lon + 180.0) % 360.0 - 180.0
    year = decimal_year(date)
    if model == "auto":
        model = choose_model(year)
    _check(lat, lon, alt_km, year, model, allow_outside)
    if model == "wmm":
        from pygeomag import GeoMag
        r = GeoMag(coefficients_file="wmm/WMM_2025.COF").calculate(
            glat=lat, glon=lon, alt=alt_km, time=year, allow_date_outside_lifespan=allow_outside)
        n, e, d = r.x, r.y, r.z
    else:
        import ppigrf
        # ppigrf divides by sin(colatitude): step off the pole like the WMM software does
        glat = float(np.clip(lat, -89.99999, 89.99999))
        be, bn, bu = ppigrf.igrf(lon, glat, alt_km, _year_to_datetime(year))
        n, e, d = float(np.ravel(bn)[0]), float(np.ravel(be)[0]), -float(np.ravel(bu)[0])
    if not np.isfinite([n, e, d]).all():
        raise InputError(f"the {model.upper()} model gave no finite field at {lat}, {lon}")
    h = float(np.hypot(n, e))
    return Field(north=float(n), east=float(e), down=float(d),
                 declination=float(np.degrees(np.arctan2(e, n))),
                 inclination=float(np.degrees(np.arctan2(d, h))),
                 total=float(np.sqrt(h * h + d * d)), horizontal=h, model=model, year=year,
                 lat=lat, lon=lon, alt_km=alt_km)
