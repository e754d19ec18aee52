"""Magnetometer calibration (the paper's reference [7]): ellipsoid fit of hard
iron (offset b) and soft iron (symmetric 3x3 W),

    calibrated = W @ (raw - b)      (uT)

so the calibrated samples lie on a sphere of radius `field_uT`. A rotation of
the ellipsoid is not observable from the magnitude alone, so W is the symmetric
solution (the one that does not rotate the sensor axes).

The magnetometer's mounting (its axes turned against the accelerometer's, the body
frame) is a rotation R on top: calibrated = R W (raw - b), the full matrix R W is not
symmetric. `align` finds R from the accelerometer: at rest the angle between gravity
and the field is the same in every orientation, so R is the rotation that makes
acc . (R W (raw - b)) constant over the log (least squares over R and that constant,
the quasi-static samples only). What constrains R is therefore the accelerometer's
frame: R carries the magnetometer into it, and an accelerometer error becomes part of R.

The fit needs the sensor turned through many orientations: data from a rotation
about one axis lie on a circle and leave the ellipsoid undetermined; such data
are refused (InputError), thin coverage gives a warning.
"""
from __future__ import annotations

import datetime as _dt
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..constants import G0
from ..errors import Fix, InputError

MIN_SAMPLES = 30
PLANAR_REFUSE = 0.10   # smallest/largest spread of the raw points: below this, a circle, not an ellipsoid
FORCE = Fix("force", "", "or fit anyway with")  # the result is then unreliable
COVERAGE_REFUSE = 0.15
COVERAGE_WARN = 0.40
RADIUS_RANGE_UT = (10.0, 200.0)  # the geomagnetic field is 22-67 uT; allow for soft-iron gain
N_CELLS = 100          # equal-area cells on the sphere for the coverage figure


@dataclass
class MagCal:
    hard_iron: np.ndarray                 # (3,) uT
    soft_iron: np.ndarray                 # (3, 3) symmetric
    field_uT: float                       # radius of the calibrated sphere
    model: str = "ellipsoid"              # or "sphere" (hard iron and one scale only)
    quality: dict = field(default_factory=dict)
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))  # mounting, from align()
    warnings: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hard_iron"] = [float(v) for v in self.hard_iron]
        d["soft_iron"] = [[float(v) for v in row] for row in self.soft_iron]
        d["rotation"] = [[float(v) for v in row] for row in self.rotation]
        d["mag_matrix"] = [[float(v) for v in row] for row in self.matrix]
        return {"format": "strapdown-magcal", "version": 2, "units": "uT",
                "formula": "calibrated = mag_matrix @ (raw - hard_iron), "
                           "mag_matrix = rotation @ soft_iron", **d}

    @property
    def matrix(self) -> np.ndarray:
        """The full 3x3 the board applies: rotation @ soft_iron."""
        return self.rotation @ self.soft_iron


def apply(cal, mag: np.ndarray) -> np.ndarray:
    """calibrated = rotation @ soft_iron @ (raw - hard_iron), row-wise; NaN rows stay NaN."""
    if isinstance(cal, (str, Path)):
        cal = load(cal)
    if isinstance(cal, dict):
        cal = from_dict(cal)
    mag = np.asarray(mag, float)
    return (mag - cal.hard_iron) @ cal.matrix.T


def save(cal: MagCal, path) -> None:
    """The calibration as JSON, written whole or not at all."""
    from ..io.jsonfile import write_json
    write_json(path, cal.to_dict())


def from_dict(d: dict) -> MagCal:
    missing = [k for k in ("hard_iron", "soft_iron") if not isinstance(d, dict) or k not in d]
    if missing:
        raise InputError(f"not a magnetometer calibration (no {' or '.join(missing)}: "
                         f"`strapdown magcal` writes one)")
    try:
        b = np.asarray(d["hard_iron"], float).reshape(3)
        w = np.asarray(d["soft_iron"], float).reshape(3, 3)
    except (ValueError, TypeError):
        raise InputError("magnetometer calibration needs hard_iron as 3 numbers and soft_iron "
                         "as 3x3 numbers") from None
    if not (np.isfinite(b).all() and np.isfinite(w).all()):
        raise InputError("magnetometer calibration holds non-finite numbers")
    if abs(np.linalg.det(w)) < 1e-12:
        raise InputError("magnetometer calibration: soft_iron is singular")
    try:
        r = np.asarray(d.get("rotation", np.eye(3)), float).reshape(3, 3)
    except (ValueError, TypeError) as e:
        raise InputError(f"magnetometer calibration: rotation must be 3x3 ({e})")
    if not np.isfinite(r).all() or not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or \
            np.linalg.det(r) < 0:
        raise InputError("magnetometer calibration: rotation is not a rotation matrix")
    return MagCal(b, w, float(d.get("field_uT", np.nan)), d.get("model", "ellipsoid"),
                  dict(d.get("quality", {})), r, list(d.get("warnings", [])), dict(d.get("meta", {})))


def load(path) -> MagCal:
    from ..io.jsonfile import read_json
    d = read_json(path, "magnetometer calibration")
    if not isinstance(d, dict):
        raise InputError(f"{path}: not a magnetometer calibration")
    return from_dict(d)


# ---- quality figures ------------------------------------------------------------------------

def _fibonacci_cells(n: int = N_CELLS) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def coverage(directions: np.ndarray, n_cells: int = N_CELLS) -> float:
    """Fraction of ~equal-area sphere cells (nearest Fibonacci point) holding a sample."""
    u = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    cells = _fibonacci_cells(n_cells)
    hit = np.unique(np.argmax(u @ cells.T, axis=1))
    return len(hit) / n_cells


def norm_residual_pct(mag: np.ndarray, radius: float | None = None) -> float:
    """RMS of (|m| - R) / R in %, R the mean norm unless given."""
    n = np.linalg.norm(mag, axis=1)
    r = float(np.mean(n)) if radius is None else float(radius)
    return float(100 * np.sqrt(np.mean((n - r) ** 2)) / r)


def _planarity(x: np.ndarray) -> float:
    s = np.linalg.svd(x - x.mean(0), compute_uv=False)
    return float(s[-1] / s[0])


# ---- the fit --------------------------------------------------------------------------------

def _fit_ellipsoid(x: np.ndarray):
    """Algebraic fit x'Ax + g'x = 1 (9 parameters; the sphere does not pass through
    the origin for any real magnetometer). Returns (b, M) with (x-b)'M(x-b) = 1."""
    s = x.std()
    c0 = x.mean(0)
    y = (x - c0) / s  # conditioning
    D = np.column_stack([y[:, 0] ** 2, y[:, 1] ** 2, y[:, 2] ** 2, 2 * y[:, 0] * y[:, 1],
                         2 * y[:, 0] * y[:, 2], 2 * y[:, 1] * y[:, 2], 2 * y[:, 0], 2 * y[:, 1],
                         2 * y[:, 2]])
    v, *_ = np.linalg.lstsq(D, np.ones(len(y)), rcond=None)
    A = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]])
    g = v[6:9]
    try:
        c = -np.linalg.solve(A, g)
    except np.linalg.LinAlgError:
        return None
    k = 1.0 + c @ A @ c
    M = A / k
    if not np.all(np.linalg.eigvalsh(M) > 0):
        return None
    return c * s + c0, M / (s * s)


def _fit_sphere(x: np.ndarray):
    # |x|^2 = 2 c.x + (r^2 - |c|^2): linear in (c, d)
    D = np.column_stack([2 * x, np.ones(len(x))])
    v, *_ = np.linalg.lstsq(D, (x * x).sum(1), rcond=None)
    c = v[:3]
    r2 = v[3] + c @ c
    if r2 <= 0:
        return None
    return c, np.eye(3) / r2


def _sqrtm_spd(M: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(M)
    return (V * np.sqrt(w)) @ V.T


def fit(mag: np.ndarray, field_uT: float | None = None, model: str = "ellipsoid",
        force: bool = False, outlier_sigma: float = 3.0) -> MagCal:
    """Fits hard and soft iron to raw magnetometer samples (N, 3) in uT.

    field_uT: radius of the calibrated sphere, e.g. the local total intensity from
    `reference_field(...).total / 1000`; default: keeps the ellipsoid's volume
    (geometric mean radius), so the calibrated norm stays in the data's own scale.
    model: 'ellipsoid' (hard + symmetric soft iron) or 'sphere' (hard iron, one scale).
    force: fit even when coverage is too poor (the result is then unreliable).
    """
    if model not in ("ellipsoid", "sphere"):
        raise InputError(f"unknown magcal model {model!r} (ellipsoid or sphere)")
    x = np.asarray(mag, float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise InputError(f"magnetometer data must be (N, 3), got {x.shape}")
    x = x[np.isfinite(x).all(1)]
    n_finite = len(x)
    # a slow magnetometer sampled with the IMU repeats its value: count each sample once
    x = np.unique(x, axis=0)
    if len(x) < MIN_SAMPLES:
        raise InputError(f"magnetometer calibration needs at least {MIN_SAMPLES} distinct samples, "
                         f"got {len(x)}")
    warnings = []
    planar = _planarity(x)
    if planar < PLANAR_REFUSE and not force:
        raise InputError(f"magnetometer samples lie near a plane (spread ratio {planar:.3f}): "
                         f"the sensor was turned about one axis only; rotate it through all "
                         f"orientations", FORCE)
    fitter = _fit_ellipsoid if model == "ellipsoid" else _fit_sphere
    keep = np.ones(len(x), bool)
    res = None
    for _ in range(3):  # refit without gross outliers (a passing magnet, a spike)
        res = fitter(x[keep])
        if res is None:
            break
        b, M = res
        r = np.sqrt(np.einsum("ij,jk,ik->i", x - b, M, x - b))  # 1 on the ellipsoid
        sig = np.std(r[keep])
        new = np.abs(r - 1) <= max(outlier_sigma * sig, 1e-9)
        if new.sum() < MIN_SAMPLES or np.array_equal(new, keep):
            break
        keep = new
    if res is None and model == "ellipsoid":
        # quote the coverage the sphere fit reports; forced, that fit is the result
        alt = fit(mag, field_uT, "sphere", force=True, outlier_sigma=outlier_sigma)
        cov = alt.quality["coverage"]
        if not force:
            raise InputError(f"magnetometer data do not fit an ellipsoid (directions cover {cov:.0%} "
                             f"of the sphere; too little rotation or strong disturbances): rotate "
                             f"the sensor through all orientations", Fix("model", "sphere", "or fit"))
        alt.warnings.insert(0, f"no ellipsoid fits these data (coverage {cov:.0%}): fitted a "
                               f"sphere (hard iron and one scale) as forced")
        return alt
    if res is None:
        raise InputError("magnetometer data do not fit a sphere: rotate the sensor through all "
                         "orientations")
    b, M = res
    raw_radius = float(np.linalg.det(M) ** (-1 / 6))
    lo, hi = RADIUS_RANGE_UT
    if not lo <= raw_radius <= hi and not force:
        # a blob of samples (the sensor hardly turned) fits a small sphere around itself
        raise InputError(f"the fitted field radius is {raw_radius:.3g} uT, not a geomagnetic field "
                         f"({lo:g}-{hi:g} uT): the sensor did not turn enough, or the magnetometer "
                         f"unit is wrong", Fix("mag_unit", "", "check"))
    W = _sqrtm_spd(M)  # unit sphere
    if field_uT is None:
        field_uT = raw_radius
    if not (np.isfinite(field_uT) and field_uT > 0):
        raise InputError(f"field_uT must be a positive number, got {field_uT}")
    W = W * field_uT
    cal_x = (x - b) @ W.T
    cov = coverage(cal_x)
    eig = np.linalg.eigvalsh(M)
    quality = {
        "samples": int(n_finite), "distinct_samples": int(len(x)), "outliers": int((~keep).sum()),
        "norm_residual_pct_raw": norm_residual_pct(x),
        "norm_residual_pct": norm_residual_pct(cal_x[keep], field_uT),
        "coverage": cov, "planarity": planar,
        "axis_ratio": float(np.sqrt(eig.max() / eig.min())),
    }
    if quality["norm_residual_pct"] > max(quality["norm_residual_pct_raw"], 1.0) and not force:
        raise InputError(f"the fit makes the field norm less constant ({quality['norm_residual_pct_raw']:.1f} % "
                         f"raw -> {quality['norm_residual_pct']:.1f} % calibrated): too little rotation "
                         f"or strong disturbances")
    if cov < COVERAGE_REFUSE and not force:
        raise InputError(f"magnetometer samples cover {cov:.0%} of the sphere of directions: too "
                         f"little to fit; rotate the sensor through all orientations", FORCE)
    if cov < COVERAGE_WARN:
        what = "soft iron" if model == "ellipsoid" else "hard iron"
        warnings.append(f"sphere coverage only {cov:.0%} (aim for > {COVERAGE_WARN:.0%}): the {what} "
                        f"is poorly determined")
    if quality["axis_ratio"] > 1.5:
        warnings.append(f"ellipsoid axis ratio {quality['axis_ratio']:.2f}: strong soft iron or a "
                        f"poor fit")
    if quality["outliers"] > 0.05 * len(x):
        warnings.append(f"{quality['outliers']} outlier samples removed (disturbances?)")
    meta = {"created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    return MagCal(b, W, float(field_uT), model, quality, np.eye(3), warnings, meta)


STATIC_TOL = 0.03        # |acc| within 3 % of g: a quasi-static sample for align()
ALIGN_MIN_SAMPLES = 30
ALIGN_MAX_COND = 1e4


def align(cal: MagCal, acc: np.ndarray, mag: np.ndarray, g: float = G0) -> MagCal:
    """Sets cal.rotation, the magnetometer's mounting in the accelerometer's frame, from
    samples of both (N, 3; raw magnetometer in uT): R minimises the spread of
    acc . R W (mag - b) over the quasi-static samples. InputError when the log does not
    determine it (too few static samples, one orientation only)."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation
    a = np.asarray(acc, float)
    m = np.asarray(mag, float)
    ok = np.isfinite(a).all(1) & np.isfinite(m).all(1)
    ok &= np.abs(np.linalg.norm(np.where(np.isfinite(a), a, 0), axis=1) - g) < STATIC_TOL * g
    if ok.sum() < ALIGN_MIN_SAMPLES:
        raise InputError(f"mounting rotation: {int(ok.sum())} quasi-static samples with the "
                         f"accelerometer (need {ALIGN_MIN_SAMPLES}); log while turning slowly")
    ua = a[ok] / np.linalg.norm(a[ok], axis=1, keepdims=True)
    um = (m[ok] - cal.hard_iron) @ cal.soft_iron.T
    um /= np.linalg.norm(um, axis=1, keepdims=True)

    def r(p):
        return np.einsum("ij,ij->i", ua, Rotation.from_rotvec(p[:3]).apply(um)) - p[3]

    p0 = np.array([0.0, 0.0, 0.0, float(np.mean(np.einsum("ij,ij->i", ua, um)))])
    sol = least_squares(r, p0, method="lm", xtol=1e-12, ftol=1e-12)
    cond = np.linalg.cond(sol.jac)
    if not np.isfinite(cond) or cond > ALIGN_MAX_COND:
        raise InputError("mounting rotation not determined by this log (too few orientations "
                         "while at rest): turn the sensor about more than one axis")
    R = Rotation.from_rotvec(sol.x[:3])
    out = MagCal(cal.hard_iron, cal.soft_iron, cal.field_uT, cal.model, dict(cal.quality),
                 R.as_matrix(), list(cal.warnings), dict(cal.meta))
    spread_raw = float(np.degrees(np.std(np.arccos(np.clip(r(np.r_[0, 0, 0, 0]), -1, 1)))))
    spread = float(np.degrees(np.std(np.arccos(np.clip(r(np.r_[sol.x[:3], 0]), -1, 1)))))
    out.quality.update(rotation_deg=float(np.degrees(R.magnitude())),
                       dip_spread_deg_before=spread_raw, dip_spread_deg=spread,
                       static_samples=int(ok.sum()))
    return out


# ---- firmware header --------------------------------------------------------------------------

def c_header(cal: MagCal, guard: str = "SD_MAG_CAL_H") -> str:
    """C99 header for the firmware: calibrated = rotation * soft_iron * (raw - hard_iron), uT."""
    # always with an exponent: SD_C pastes an f suffix, and "3f" is not a C literal
    f = lambda v: f"SD_C({float(v):.9e})"  # noqa: E731
    rows = ",\n    ".join("{" + ", ".join(f(v) for v in row) + "}" for row in cal.matrix)
    q = cal.quality
    return f"""/* Magnetometer calibration generated by `strapdown magcal` ({cal.meta.get('created', '')}).
 * calibrated = SD_MAG_SOFT_IRON * (raw - SD_MAG_HARD_IRON), all in uT.
 * model {cal.model}; calibrated field {cal.field_uT:.4g} uT; norm residual {q.get('norm_residual_pct', float('nan')):.2f} %;
 * sphere coverage {q.get('coverage', float('nan')):.0%}. */
#ifndef {guard}
#define {guard}

#include "sd_real.h"

#define SD_MAG_FIELD_UT {f(cal.field_uT)}

static const sd_real SD_MAG_HARD_IRON[3] = {{{', '.join(f(v) for v in cal.hard_iron)}}};

static const sd_real SD_MAG_SOFT_IRON[3][3] = {{
    {rows}
}};

#endif /* {guard} */
"""
