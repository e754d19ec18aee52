"""Noise identification from the Allan variance (IEEE Std 952-1997 annex C,
El-Sheimy, Hou & Niu 2008) and its use by the filters.

Model of the Allan variance of rate data (two-sided PSD conventions):

    AVAR(tau) = 3 Q^2 / tau^2      quantisation        Q  [unit * s]
              + N^2 / tau          white noise (ARW)   N  [unit / sqrt(Hz)]
              + (2 ln2 / pi) B^2   bias instability    B  [unit]
              + K^2 tau / 3        random walk (RRW)   K  [unit / s / sqrt(Hz)]
              + R^2 tau^2 / 2      rate ramp           R  [unit / s]

fitted by least squares on AVAR, non-negative coefficients, each point
weighted by its confidence interval (var AVAR ~ 2 AVAR^2 / EDF, iterated on
the model). The paper's discrete per-sample values at the data rate fs:

    sigma_wn = N * sqrt(fs)     (std of each white-noise sample)
    sigma_rw = K / sqrt(fs)     (std of each random-walk increment)

Noise JSON (shared with `strapdown simulate`):
    {"rate": fs, "gyr": {"N": [3], "K": [3], "B": [3], "Q": [3], "R": [3],
     "sigma_wn": [3], "sigma_rw": [3], "N_err": [3], ...}, "acc": {...}, "mag": {...}}
SI units (rad/s, m/s^2, uT), null where a term is not significant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from ..errors import InputError
from ..constants import DEFAULT_MAG_REF_NED_UT, G0
from ..frames import check_frame, ned_to_frame
from ..io.atomic import atomic_path, figure_path, write_text
from ..io.jsonfile import write_json
from .allan import AllanResult, edf_simple

TERMS = ("Q", "N", "B", "K", "R")
ALPHA = {"Q": 2, "N": 0, "B": -1, "K": -2, "R": -2}  # power-law type used for the EDF
SLOPE = {"Q": -1.0, "N": -0.5, "B": 0.0, "K": 0.5, "R": 1.0}  # ADEV log-log slope
UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": "uT"}
B_FACTOR = 2 * math.log(2) / math.pi
# Neighbouring Allan points share data; the least-squares errors are scaled by
# this factor (times sqrt(points per octave)), calibrated on simulated white
# + random-walk noise so that recovered values fall within their errors.
ERR_INFLATION = 1.8
SIGNIFICANCE = 2.5  # a term is kept when its coefficient exceeds this many standard errors
MIN_SHARE = 0.05    # ... and contributes at least this share of AVAR at some measured tau


def basis(tau, term: str) -> np.ndarray:
    tau = np.asarray(tau, float)
    return {"Q": 3.0 / tau ** 2, "N": 1.0 / tau, "B": np.full_like(tau, B_FACTOR),
            "K": tau / 3.0, "R": tau ** 2 / 2.0}[term]


def model_avar(tau, params: dict) -> np.ndarray:
    """AVAR of the model; params maps term -> value (None/NaN = absent)."""
    tau = np.asarray(tau, float)
    out = np.zeros_like(tau)
    for t in TERMS:
        v = params.get(t)
        if v is not None and np.isfinite(v):
            out += v ** 2 * basis(tau, t)
    return out


@dataclass
class ChannelFit:
    params: dict   # term -> value or None (not significant)
    errors: dict   # term -> standard error or None
    upper: dict    # term -> upper bound (value + 2 err, or 2-sigma limit when absent)
    z: dict        # term -> coefficient / error (significance), None if never fitted
    chi2: float    # reduced chi-square of the weighted fit


def _solve(A, y, s):
    J = A / s[:, None]
    c, _ = nnls(J, y / s)
    return c


def _fit_terms(tau, avar, edf_of, terms, n_phase, m, inflation):
    """IRLS: weights from the model (not the noisy point), EDF from the term dominating each tau."""
    A = np.column_stack([basis(tau, t) for t in terms])
    edf = edf_of(np.zeros(len(tau), int))
    s = avar * np.sqrt(2.0 / edf)
    c = _solve(A, avar, s)
    for _ in range(4):
        contrib = A * c
        model = contrib.sum(axis=1)
        if not np.all(model > 0):
            break
        alpha = np.array([ALPHA[terms[j]] for j in np.argmax(contrib, axis=1)])
        edf = edf_simple(n_phase, m, alpha)
        s = model * np.sqrt(2.0 / edf)
        c = _solve(A, avar, s)
    J = A / s[:, None]
    resid = (avar - A @ c) / s
    dof = max(len(tau) - len(terms), 1)
    chi2 = float(resid @ resid / dof)
    try:
        cov = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(J.T @ J)
    err = np.sqrt(np.maximum(np.diag(cov), 0.0)) * inflation * max(1.0, math.sqrt(chi2))
    return c, err, chi2, A


def fit_channel(tau, avar, m, n_samples: int, terms=TERMS, level: float = SIGNIFICANCE,
                points_per_octave: float = 1.0) -> ChannelFit:
    tau = np.asarray(tau, float)
    avar = np.asarray(avar, float)
    ok = np.isfinite(avar) & (avar > 0)
    tau, avar, m = tau[ok], avar[ok], np.asarray(m)[ok]
    if tau.size < 2:
        raise InputError("too few Allan points to fit a noise model")
    n_phase = n_samples + 1
    inflation = ERR_INFLATION * math.sqrt(max(points_per_octave, 1.0))
    active = list(terms)
    z_seen = {t: None for t in TERMS}

    def edf_of(_):
        return edf_simple(n_phase, m, 0)

    while True:
        # a term needs at least a couple of points beyond the others to be identified
        active = active[:max(1, min(len(active), tau.size - 1))]
        c, err, chi2, A = _fit_terms(tau, avar, edf_of, active, n_phase, m, inflation)
        # share of the model at the tau where the term matters most
        rel = np.max((A * c) / (A @ c)[:, None], axis=0)
        z = np.where(err > 0, c / np.where(err > 0, err, 1.0), np.inf)
        for t, zz in zip(active, z):
            z_seen[t] = float(zz)
        weak = [(zz, t) for zz, t, r in zip(z, active, rel) if zz < level or r < MIN_SHARE]
        if not weak or len(active) == 1:
            break
        active.remove(min(weak)[1])
    params, errors, upper = {}, {}, {}
    for t in TERMS:
        params[t] = errors[t] = None
    for t, cj, ej in zip(active, c, err):
        if cj > 0 and (ej == 0 or cj / ej >= level):
            v = math.sqrt(cj)
            params[t] = v
            errors[t] = ej / (2 * v)
    # upper limits: refit each absent term alone on top of the kept ones
    for t in TERMS:
        if params[t] is not None:
            upper[t] = params[t] + 2 * errors[t]
            continue
        if t not in terms:
            upper[t] = None
            continue
        trial = [u for u in terms if params[u] is not None] + [t]
        c2, e2, _, _ = _fit_terms(tau, avar, edf_of, trial, n_phase, m, inflation)
        upper[t] = math.sqrt(max(c2[-1], 0.0) + level * e2[-1])
    return ChannelFit(params, errors, upper, z_seen, chi2)


def _group_axes(columns):
    """Column names -> {group: [(axis index, column index), ...]}."""
    groups: dict = {}
    for i, name in enumerate(columns):
        if "_" in name and name.rsplit("_", 1)[1] in ("x", "y", "z"):
            g, ax = name.rsplit("_", 1)
            groups.setdefault(g, []).append(("xyz".index(ax), i))
        else:
            groups.setdefault("ch", []).append((len(groups.get("ch", [])), i))
    return groups


def identify(res: AllanResult, terms=TERMS, level: float = SIGNIFICANCE) -> dict:
    """Noise JSON dict from an Allan result (columns named gyr_x ... mag_z)."""
    fs = float(res.rate)
    ppo = _points_per_octave(res.tau)
    out: dict = {"rate": fs, "samples": int(res.samples),
                 "tau_range": [float(res.tau[0]), float(res.tau[-1])]}
    for g, axes in _group_axes(res.columns).items():
        width = 3 if g in UNITS else max(a for a, _ in axes) + 1
        d = {k: [None] * width for k in (*TERMS, "sigma_wn", "sigma_rw",
                                          *(f"{t}_err" for t in TERMS), *(f"{t}_ul" for t in TERMS),
                                          "chi2")}
        d["unit"] = UNITS.get(g, "unit")
        d["columns"] = [None] * width
        for a, i in axes:
            f = fit_channel(res.tau, res.avar[:, i], res.clusters, res.samples, terms, level, ppo)
            d["columns"][a] = res.columns[i]
            for t in TERMS:
                d[t][a] = f.params[t]
                d[f"{t}_err"][a] = f.errors[t]
                d[f"{t}_ul"][a] = f.upper[t]
            d["chi2"][a] = f.chi2
            if f.params["N"] is not None:
                d["sigma_wn"][a] = f.params["N"] * math.sqrt(fs)
            if f.params["K"] is not None:
                d["sigma_rw"][a] = f.params["K"] / math.sqrt(fs)
        out[g] = d
    return out


def _points_per_octave(tau) -> float:
    tau = np.asarray(tau, float)
    if tau.size < 2:
        return 1.0
    return max(1.0, (tau.size - 1) / math.log2(tau[-1] / tau[0]))


def channel_params(noise: dict, group: str, axis: int) -> dict:
    d = noise[group]
    return {t: d[t][axis] for t in TERMS if t in d}


def refined_intervals(res: AllanResult, noise: dict) -> AllanResult:
    """Confidence intervals with the EDF of the fitted term dominating each tau."""
    alpha = np.zeros(res.adev.shape, int)
    for g, axes in _group_axes(res.columns).items():
        if g not in noise:
            continue
        for a, i in axes:
            p = channel_params(noise, g, a)
            contrib = np.column_stack([(p.get(t) or 0.0) ** 2 * basis(res.tau, t) for t in TERMS])
            if contrib.max() > 0:
                alpha[:, i] = [ALPHA[TERMS[j]] for j in np.argmax(contrib, axis=1)]
    return res.with_alpha(alpha)


# --- simulation from parameters (for the plot and the tests) ----------------------------

def simulate(params: dict, n: int, rate: float, rng=None) -> np.ndarray:
    """(n,) rate samples with the given Q, N, B, K, R (None = absent), drawn by
    the simulator's sensor model (strapdown.sensors) on one axis: one noise
    generator for the whole project."""
    from ..sensors.sensor_models import SensorModel
    g = lambda k: params.get(k) or None  # noqa: E731
    model = SensorModel(white=g("N"), random_walk=g("K"), bias_instability=g("B"),
                        bias_model="fft", quant_noise=g("Q"), rate_ramp=g("R"))
    y, _ = model.apply(np.zeros((n, 3)), float(rate), np.random.default_rng(rng))
    return y[:, 0]


# --- files ------------------------------------------------------------------------------

def save_noise(noise: dict, path) -> None:
    write_json(path, noise, indent=1)


def load_noise(path) -> dict:
    """Reads and checks a noise JSON file (InputError when unusable)."""
    from ..io.jsonfile import read_json
    p = Path(path)
    d = read_json(p, "noise file")
    if not isinstance(d, dict) or not isinstance(d.get("rate"), (int, float)) or not d["rate"] > 0:
        raise InputError(f"{p.name}: noise file needs a positive 'rate'")
    groups = [g for g in UNITS if g in d]
    if not groups:
        raise InputError(f"{p.name}: noise file has none of 'gyr', 'acc', 'mag'")
    for g in groups:
        if not isinstance(d[g], dict):
            raise InputError(f"{p.name}: '{g}' must be an object")
        for t in (*TERMS, "sigma_wn", "sigma_rw"):
            v = d[g].get(t)
            if v is None:
                d[g][t] = [None] * 3
                continue
            if not isinstance(v, list) or len(v) != 3 or any(
                    x is not None and (not isinstance(x, (int, float)) or not x >= 0) for x in v):
                raise InputError(f"{p.name}: {g}.{t} must be 3 non-negative numbers or null")
    return d


def kalibr_yaml(noise: dict, path, inflate: float = 1.0, rostopic: str = "/imu0") -> None:
    """Kalibr imu.yaml: noise densities (N) and random walks (K), worst axis,
    times `inflate`; an absent random walk is written as its upper limit."""
    if not inflate > 0:
        raise InputError(f"inflate must be positive, got {inflate}")

    def worst(g, t):
        d = noise.get(g) or {}
        vals = [v for v in d.get(t, []) if v is not None]
        if not vals:
            vals = [v for v in d.get(f"{t}_ul", []) if v is not None]
        if not vals:
            raise InputError(f"Kalibr needs {g} {t}: not identified in the noise data")
        return max(vals) * inflate

    import yaml
    doc = {"accelerometer_noise_density": worst("acc", "N"),
           "accelerometer_random_walk": worst("acc", "K"),
           "gyroscope_noise_density": worst("gyr", "N"),
           "gyroscope_random_walk": worst("gyr", "K"),
           "rostopic": rostopic,
           "update_rate": float(noise["rate"])}
    write_text(path, yaml.safe_dump(doc, sort_keys=False))


# --- filter parameters -----------------------------------------------------------------

def filter_params(noise: dict, rate: float, acc_ref=None, mag_ref=None, frame: str = "ned",
                  method: int = 0, samples: int = 20000, seed: int = 0) -> dict:
    """EKF parameters from identified noise, for a filter fed at `rate` Hz.

    gyr_noise (3,): N, rad/s/sqrt(Hz); bias_rw (3,): K, rad/s/sqrt(s) (0 where
    no random walk was identified); meas_var (4,): variances of the TRIAD
    quaternion components, obtained by a seeded Monte Carlo through the C
    TRIAD (strapdown._core64.triad) of accelerometer and magnetometer white
    noise at `rate` (per-sample std N sqrt(rate)), averaged over uniformly
    random attitudes (equal on the four components, so the same R in the
    EKFs' navigation-frame error basis, docs/filters.md). acc_ref (m/s^2) defaults to gravity in `frame`, mag_ref
    (uT, navigation frame) to a mid-latitude field [20, 0, 45] NED. A sensor
    (or axis) without an identified N contributes no measurement noise.
    """
    from .. import _core64 as core

    if not rate > 0:
        raise InputError(f"filter rate must be positive, got {rate}")
    frame = check_frame(frame)
    g = noise.get("gyr") or {}

    def vec(d, t, fill=0.0):
        v = d.get(t) or [None] * 3
        return np.array([fill if x is None else float(x) for x in v])

    if all(x is None for x in (g.get("N") or [None])):
        raise InputError("noise data has no gyroscope white noise N: cannot set the filter")
    gyr_noise = vec(g, "N")
    bias_rw = vec(g, "K")
    up = 1.0 if frame == "ned" else -1.0
    acc_ref = np.array([0.0, 0.0, -G0 * up]) if acc_ref is None else np.asarray(acc_ref, float)
    if mag_ref is None:
        mag_ref = ned_to_frame(DEFAULT_MAG_REF_NED_UT, frame)
    mag_ref = np.asarray(mag_ref, float)
    s_acc = vec(noise.get("acc") or {}, "N") * math.sqrt(rate)
    s_mag = vec(noise.get("mag") or {}, "N") * math.sqrt(rate)
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((samples, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    Rm = core.quat_to_dcm(np.ascontiguousarray(q)).reshape(-1, 3, 3)  # body -> nav
    acc_b = np.einsum("nji,j->ni", Rm, acc_ref)  # R^T ref
    mag_b = np.einsum("nji,j->ni", Rm, mag_ref)
    acc_n = acc_b + s_acc * rng.standard_normal((samples, 3))
    mag_n = mag_b + s_mag * rng.standard_normal((samples, 3))
    q0, _ = core.triad(np.ascontiguousarray(acc_b), np.ascontiguousarray(mag_b), acc_ref, mag_ref, method)
    q1, fl = core.triad(np.ascontiguousarray(acc_n), np.ascontiguousarray(mag_n), acc_ref, mag_ref, method)
    ok = fl == 0
    sign = np.sign(np.sum(q0 * q1, axis=1, keepdims=True))
    sign[sign == 0] = 1.0
    dq = (q1 * sign - q0)[ok]
    meas_var = np.full(4, float(np.mean(dq ** 2)))  # attitude-averaged: the same on each component
    return {"gyr_noise": gyr_noise, "bias_rw": bias_rw, "meas_var": meas_var}


# --- plot -------------------------------------------------------------------------------

def plot(res: AllanResult, noise: dict, path, seed: int = 0) -> None:
    """Log-log Allan deviation per sensor like the paper's Fig. 2: each axis
    with its confidence band, the fitted terms as asymptotes (dashed), and
    the Allan deviation of noise simulated from the fitted parameters (dotted).
    Returns the path written (.png added to a name without a suffix)."""
    path = figure_path(path)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .allan import allan_deviation

    groups = _group_axes(res.columns)
    fig, axs = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4.4), squeeze=False)
    n_sim = int(min(res.samples, 2_000_000))
    colors = ["tab:red", "tab:green", "tab:blue"]
    for ax, (g, axes) in zip(axs[0], groups.items()):
        for a, i in axes:
            col = colors[a % 3] if g in UNITS else None
            lbl = res.columns[i]
            line, = ax.loglog(res.tau, res.adev[:, i], color=col, lw=1.4, label=lbl)
            col = line.get_color()
            ax.fill_between(res.tau, res.lo[:, i], res.hi[:, i], color=col, alpha=0.18, lw=0)
            p = channel_params(noise, g, a) if g in noise else {}
            for t in TERMS:
                v = p.get(t)
                if v is not None:
                    ax.loglog(res.tau, np.sqrt(v ** 2 * basis(res.tau, t)), "--", color=col, lw=0.8,
                              alpha=0.8)
            if any(v is not None for v in p.values()):
                sim = simulate(p, n_sim, res.rate, np.random.default_rng([seed, i]))
                r = allan_deviation(sim, res.rate, taus=res.tau[res.tau <= (n_sim - 1) / 2 / res.rate])
                ax.loglog(r.tau, r.adev[:, 0], ":", color=col, lw=1.6)
        ax.set_xlabel("tau [s]")
        ax.set_ylabel(f"Allan deviation [{UNITS.get(g, 'unit')}]")
        ax.set_title({"gyr": "gyroscope", "acc": "accelerometer", "mag": "magnetometer"}.get(g, g))
        ax.grid(True, which="both", alpha=0.3)
        h, lab = ax.get_legend_handles_labels()
        from matplotlib.lines import Line2D
        h += [Line2D([], [], color="k", ls="--", lw=0.8), Line2D([], [], color="k", ls=":", lw=1.6)]
        lab += ["fitted terms", "simulated from fit"]
        ax.legend(h, lab, fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path


# --- report -----------------------------------------------------------------------------

def table(noise: dict) -> str:
    """Text table in the layout of the paper's Tables 1-2, plus the continuous values."""
    lines = []
    names = {"gyr": "gyroscope", "acc": "accelerometer", "mag": "magnetometer"}
    fmt = lambda v: "-" if v is None else f"{v:.4g}"  # noqa: E731
    for g in [k for k in ("gyr", "acc", "mag") if k in noise] + [k for k in noise if k == "ch"]:
        d = noise[g]
        u = d.get("unit", "")
        lines.append(f"{names.get(g, g)} ({u}, {noise['rate']:g} Hz)")
        lines.append(f"  {'axis':<5}{'sigma_wn':>12}{'sigma_rw':>12}{'N /rtHz':>12}{'K /s/rtHz':>12}"
                     f"{'B':>12}{'Q s':>12}{'R /s':>12}")
        for a in range(len(d["N"])):
            col = (d.get("columns") or [None] * 3)[a]
            if col is None and g in UNITS:
                continue
            ax = "XYZ"[a] if g in UNITS else str(a)
            row = [d["sigma_wn"][a], d["sigma_rw"][a], d["N"][a], d["K"][a], d["B"][a], d["Q"][a], d["R"][a]]
            lines.append(f"  {ax:<5}" + "".join(f"{fmt(v):>12}" for v in row))
    return "\n".join(lines)


def filter_params_for(noise: dict, inp, mag, rate: float, frame: str) -> dict:
    """filter_params for prepared attitude inputs (strapdown.attitude.prepare). The
    Monte Carlo through TRIAD needs the references in the sensors' units: g for the
    accelerometer, the measured field strength for the magnetometer."""
    mag_norm = float(np.nanmedian(np.linalg.norm(mag, axis=1)))
    mag_ref = inp.mag_ref.astype(float)
    return filter_params(noise, rate, inp.acc_ref.astype(float) * G0,
                         mag_ref / np.linalg.norm(mag_ref) * mag_norm, frame)
