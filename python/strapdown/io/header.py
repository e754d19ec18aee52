"""The `# key: value` lines a strapdown CSV log starts with: what the next command
needs to read the log right. Written by `simulate`, `record` and every other writer of
the canonical layout; read by io.csvfile, which puts the values in Recording.meta.

| key | value | used by |
|---|---|---|
| frame | ned or enu: the navigation frame of the truth / on-board quaternions | every reader (its frame keyword overrides) |
| mag_ref_ned | reference field N E D in uT | estimate, evaluate, hil (a given field or place overrides: pipeline.Setup) |
| field | where the reference came from (model, place, date), free text | shown |
| units | t s, gyr rad/s, acc m/s2, mag uT | the reader, when the column names carry none |
| rate | nominal sample rate in Hz | the reader, when there is no time column (its rate keyword overrides) |
| axes | the body frame's axes, free text | shown |
"""
from __future__ import annotations

import math

from ..errors import InputError
from ..frames import check_frame

SI_UNITS = {"t": "s", "gyr": "rad/s", "acc": "m/s2", "mag": "uT"}
BODY_AXES = "x forward, y right, z down (docs/conventions.md)"


def header_lines(frame: str | None = None, mag_ref_ned=None, field: str | None = None,
                 rate: float | None = None, units: dict | None = None,
                 axes: str | None = BODY_AXES) -> str:
    """The header block (ending in a newline, or empty); None values are left out."""
    out = []
    if frame is not None:
        out.append(("frame", check_frame(frame)))
    if mag_ref_ned is not None:
        out.append(("mag_ref_ned", " ".join(f"{float(v):.7g}" for v in mag_ref_ned)))
    if field:
        out.append(("field", field))
    out.append(("units", ", ".join(f"{k} {v}" for k, v in (units or SI_UNITS).items())))
    if rate is not None and rate > 0:
        out.append(("rate", f"{float(rate):.6g}"))
    if axes:
        out.append(("axes", axes))
    return "".join(f"# {k}: {v}\n" for k, v in out)


def parse(meta: dict, src: str) -> dict:
    """Typed values of the raw `key: value` strings of a log header (unknown keys are
    kept as they are). Raises InputError naming the line at fault."""
    out = dict(meta)
    if "frame" in meta:
        fr = str(meta["frame"]).lower()
        if fr not in ("ned", "enu"):
            raise InputError(f"{src}: header line 'frame: {meta['frame']}' is not ned or enu")
        out["frame"] = fr
    if "mag_ref_ned" in meta:
        try:
            v = [float(x) for x in str(meta["mag_ref_ned"]).replace(",", " ").split()]
        except ValueError:
            v = []
        if len(v) != 3 or not all(math.isfinite(x) for x in v) or not any(v):
            raise InputError(f"{src}: header line 'mag_ref_ned: {meta['mag_ref_ned']}' is not "
                             "three finite numbers N E D in uT")
        out["mag_ref_ned"] = v
    if "units" in meta:
        units = {}
        for part in str(meta["units"]).split(","):
            kv = part.split()
            if len(kv) != 2 or kv[0] not in SI_UNITS:
                raise InputError(f"{src}: header line 'units: {meta['units']}': expected "
                                 "'t s, gyr rad/s, acc m/s2, mag uT' (any of them, any unit)")
            units[kv[0]] = kv[1]
        out["units"] = units
    if "rate" in meta:
        try:
            r = float(str(meta["rate"]).split()[0])
        except (ValueError, IndexError):
            r = math.nan
        if not (math.isfinite(r) and r > 0):
            raise InputError(f"{src}: header line 'rate: {meta['rate']}' is not a positive number (Hz)")
        out["rate"] = r
    return out
