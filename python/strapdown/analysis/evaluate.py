"""Accuracy against a reference orientation: the BROAD metrics (Laidig et al.
2021, "BROAD - A Benchmark for Robust Inertial Orientation Estimation").

    q_err = q_est * q_ref^-1                 (error in the earth frame)
    total       = 2 acos |w|
    heading     = 2 atan |z / w|             (about the vertical)
    inclination = 2 acos sqrt(w^2 + z^2)     (tilt)

RMSE over the `movement` samples (all samples when there is no mask), NaN
(reference lost, filter not yet initialised) ignored. Works on any Recording
with q_ref, in its own frame (BROAD: ENU).

Baselines from other projects, run on the same data: `vqf` (Laidig & Seel 2023,
default parameters, 9D) and `imufusion` (x-io Fusion AHRS, default settings). Running
the filters and the baselines on a log and scoring them: strapdown.pipeline.evaluate.
"""
from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field

import numpy as np

from ..constants import G0
from ..errors import InputError
from ..quat import conj as quat_conj, mul as quat_mul

METRICS = ("total", "heading", "inclination")
BASELINES = ("vqf", "imufusion")
# ENU -> NED: 180 deg about (1, 1, 0)/sqrt(2); v_ned = q * v_enu * q^-1
Q_NED_FROM_ENU = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0])


def error_quaternion(q_est, q_ref) -> np.ndarray:
    """q_est * q_ref^-1, both normalised (earth-frame error); NaN rows stay NaN."""
    q_est = np.asarray(q_est, float)
    q_ref = np.asarray(q_ref, float)
    if q_est.shape != q_ref.shape or q_est.ndim != 2 or q_est.shape[1] != 4:
        raise InputError(f"estimate {q_est.shape} and reference {q_ref.shape} must both be (N, 4)")
    with np.errstate(invalid="ignore", divide="ignore"):
        e = q_est / np.linalg.norm(q_est, axis=1, keepdims=True)
        r = q_ref / np.linalg.norm(q_ref, axis=1, keepdims=True)
        qe = quat_mul(e, quat_conj(r))
        return qe / np.linalg.norm(qe, axis=1, keepdims=True)


def error_angles(q_est, q_ref) -> dict[str, np.ndarray]:
    """Per-sample total, heading and inclination error in rad (NaN where undefined)."""
    qe = error_quaternion(q_est, q_ref)
    w, z = qe[:, 0], qe[:, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "total": 2 * np.arccos(np.clip(np.abs(w), 0, 1)),
            "heading": 2 * np.arctan(np.abs(z / w)),
            "inclination": 2 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0, 1)),
        }


def rmse(q_est, q_ref, movement=None) -> dict:
    """RMSE in degrees of each metric over the movement samples, NaN ignored;
    also the number of samples counted and of those skipped as NaN."""
    ang = error_angles(q_est, q_ref)
    sel = np.ones(len(q_ref), bool) if movement is None else np.asarray(movement, bool).reshape(-1)
    if sel.shape != (len(q_ref),):
        raise InputError(f"movement mask has {sel.size} entries, expected {len(q_ref)}")
    out = {}
    valid = sel & np.isfinite(ang["total"])
    for k, v in ang.items():
        x = v[valid]
        out[f"{k}_rmse_deg"] = float(np.degrees(np.sqrt(np.mean(x * x)))) if len(x) else float("nan")
    out["samples"] = int(valid.sum())
    out["nan_skipped"] = int((sel & ~valid).sum())
    return out


# ---- baselines ------------------------------------------------------------------------------

def available_baselines() -> list[str]:
    return [b for b in BASELINES if importlib.util.find_spec(b) is not None]


def check_baselines(baselines=None) -> list[str]:
    """The baselines to run: None means every installed one; a name that is unknown or
    not installed is an InputError."""
    if baselines is None:
        return available_baselines()
    for b in baselines:
        if b not in BASELINES:
            raise InputError(f"unknown baseline {b!r} (known: {', '.join(BASELINES)})")
    missing = [b for b in baselines if b not in available_baselines()]
    if missing:
        raise InputError(f"baseline(s) not installed: {', '.join(missing)}")
    return list(baselines)


def _frame_from_enu(q_enu: np.ndarray, frame: str) -> np.ndarray:
    return q_enu if frame == "enu" else quat_mul(Q_NED_FROM_ENU, q_enu)


def _clean_mag(m: np.ndarray) -> np.ndarray:
    # a missing magnetometer sample is zero, which VQF and Fusion skip (held, a stale field
    # would be fused for as long as the field is missing)
    m = np.array(m, float)
    m[~np.isfinite(m).all(1)] = 0.0
    return np.ascontiguousarray(m)


def _clean(a: np.ndarray) -> np.ndarray:
    # other libraries spread NaN; hold the last finite sample instead (counted by the reader)
    a = np.array(a, float)
    bad = ~np.isfinite(a).all(1)
    if bad.any() and not bad.all():
        # leading bad rows take the first finite sample: zeros would feed them a free fall
        idx = np.where(~bad, np.arange(len(a)), int(np.argmax(~bad)))
        np.maximum.accumulate(idx, out=idx)
        a = a[idx]
    a[~np.isfinite(a)] = 0.0
    return np.ascontiguousarray(a)


def has_mag(rec) -> bool:
    """False for 6-axis data (no finite magnetometer sample): heading from the gyro only."""
    return rec.mag is not None and bool(np.isfinite(rec.mag).all(1).any())


def run_vqf(rec) -> np.ndarray:
    """VQF 9D with its default parameters (6D without a magnetometer); its earth
    frame is ENU."""
    import vqf
    ts = 1.0 / rec.rate
    v = vqf.VQF(ts)
    if not has_mag(rec):
        out = v.updateBatch(_clean(rec.gyr), _clean(rec.acc))
        return _frame_from_enu(np.asarray(out["quat6D"], float), rec.frame)
    out = v.updateBatch(_clean(rec.gyr), _clean(rec.acc), _clean_mag(rec.mag))
    return _frame_from_enu(np.asarray(out["quat9D"], float), rec.frame)


def run_imufusion(rec) -> np.ndarray:
    """x-io Fusion AHRS with its default settings (gyro deg/s, acc g); without a
    magnetometer its update_no_magnetometer."""
    import imufusion
    conv = imufusion.CONVENTION_ENU if rec.frame == "enu" else imufusion.CONVENTION_NED
    settings = imufusion.AhrsSettings()
    # attributes, not constructor keywords: imufusion 1.3.3 ignores convention= in the constructor
    settings.convention = conv
    settings.sample_rate = rec.rate
    ahrs = imufusion.Ahrs()
    ahrs.set_settings(settings)
    gyr = np.degrees(_clean(rec.gyr))
    acc = _clean(rec.acc) / G0
    six = not has_mag(rec)
    mag = None if six else _clean_mag(rec.mag)
    dt = np.diff(rec.t, prepend=rec.t[0] - 1.0 / rec.rate)
    q = np.empty((len(rec), 4))
    last = 1.0 / rec.rate
    for i in range(len(rec)):
        if abs(dt[i] - last) > 1e-9:  # non-uniform steps: tell Fusion each sample's dt
            last = float(dt[i])
            ahrs.set_sample_period(last)
        if six:
            ahrs.update_no_magnetometer(gyr[i], acc[i])
        else:
            ahrs.update(gyr[i], acc[i], mag[i])
        q[i] = ahrs.get_quaternion()
    return q


BASELINE_RUNNERS = {"vqf": run_vqf, "imufusion": run_imufusion}


def to_true_north(q: np.ndarray, mag_ref_ned, frame: str) -> np.ndarray:
    """Baselines take no reference field: their heading is from magnetic north. Given
    the field (N, E, D), turn their earth frame by the declination so that they are
    scored against a true-north reference like Strapdown's filters."""
    dec = math.atan2(float(mag_ref_ned[1]), float(mag_ref_ned[0]))
    if dec == 0.0:
        return q
    # NED: z down, a turn by +dec takes north to magnetic north; ENU: z up, the opposite sense
    ang = dec if frame == "ned" else -dec
    return quat_mul(np.array([math.cos(ang / 2), 0.0, 0.0, math.sin(ang / 2)]), q)


def run_baseline(name: str, rec, mag_ref_ned=None) -> np.ndarray:
    q = BASELINE_RUNNERS[name](rec)
    return q if mag_ref_ned is None else to_true_north(q, mag_ref_ned, rec.frame)


# ---- whole evaluations ------------------------------------------------------------------------

@dataclass
class Evaluation:
    trials: dict = field(default_factory=dict)    # trial -> method -> rmse dict
    mean: dict = field(default_factory=dict)      # method -> metric -> mean over trials
    groups: dict = field(default_factory=dict)    # BROAD group -> method -> metric -> mean
    trial_groups: dict = field(default_factory=dict)  # trial -> [group names] (from trials.json)
    methods: list = field(default_factory=list)
    errors: dict = field(default_factory=dict)    # trial -> method -> per-sample total error (deg)
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"metrics": "BROAD (Laidig et al. 2021): RMSE over movement samples, deg",
                "methods": self.methods, "trials": self.trials, "mean": self.mean,
                "groups": self.groups, "meta": self.meta}


def require_truth(rec) -> None:
    if rec.q_ref is None:
        raise InputError(f"{rec.meta.get('source', 'input')}: no reference quaternion to evaluate "
                         f"against (CSV: q_w,q_x,q_y,q_z columns)")
    if not np.isfinite(rec.q_ref).all(1).any():
        raise InputError(f"{rec.meta.get('source', 'input')}: the reference quaternion is all NaN")


def score(rec, qs: dict) -> tuple[dict, dict]:
    """(method -> rmse dict, method -> per-sample total error deg) of given estimates."""
    require_truth(rec)
    res, err = {}, {}
    for name, q in qs.items():
        res[name] = rmse(q, rec.q_ref, rec.movement)
        err[name] = np.degrees(error_angles(q, rec.q_ref)["total"])
    return res, err


def add_trial(ev: Evaluation, name: str, res: dict, err: dict | None = None) -> None:
    ev.trials[name] = res
    if err is not None:
        ev.errors[name] = err
    for m in res:
        if m not in ev.methods:
            ev.methods.append(m)


def _means(ev: Evaluation, names) -> dict:
    out = {}
    for m in ev.methods:
        out[m] = {}
        for k in METRICS:
            vals = [ev.trials[n][m][f"{k}_rmse_deg"] for n in names if m in ev.trials[n]]
            out[m][f"{k}_rmse_deg"] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
        out[m]["trials"] = sum(m in ev.trials[n] for n in names)
    return out


def broad_groups(trial_path) -> list[str] | None:
    """The BROAD groups of a trial, from the trials.json next to it (None if absent)."""
    import json
    from pathlib import Path
    p = Path(trial_path)
    f = p.parent / "trials.json"
    if not f.is_file():
        return None
    try:
        info = json.loads(f.read_text()).get("trials", {}).get(p.stem)
    except (OSError, ValueError, AttributeError):
        return None
    return list(info.get("groups", [])) if isinstance(info, dict) else None


def finish(ev: Evaluation) -> Evaluation:
    """Means over trials per method, and per BROAD group when the trials' groups are known."""
    if not ev.trials:
        raise InputError("no trials to evaluate")
    ev.mean = _means(ev, list(ev.trials))
    groups: dict[str, list] = {}
    for name, gs in ev.trial_groups.items():
        for g in gs or []:
            if g != "all_trials" and name in ev.trials:
                groups.setdefault(g, []).append(name)
    ev.groups = {g: _means(ev, names) for g, names in groups.items()}
    return ev
