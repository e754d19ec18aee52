"""Per-axis sensor error models, composable and seeded (docs/sensors.md).

Every term is stated in continuous time, so a model means the same at any
sample rate:
  white          N  unit/sqrt(Hz)     per-sample sigma = N * sqrt(rate)
  random_walk    K  unit/s/sqrt(Hz)   bias increment per sample = K / sqrt(rate)
  bias_instab.   B  unit (IEEE 952)   flicker approximation (13 Gauss-Markov terms,
                                      correlation times bias_tau * 10^[-1.5, 1.5]) or
                                      one Gauss-Markov term of correlation time bias_tau
  quant_noise    Q  unit*s            white "angle" noise, Allan 3 Q^2 / tau^2
  rate_ramp      R  unit/s^2          deterministic drift R * t
plus a constant bias, a turn-on bias drawn once per run, a 3x3 matrix on the
true signal (scale/misalignment; the magnetometer's soft iron), saturation
at +-range and output rounding to the LSB. The magnetometer's hard iron is
its constant `bias`.

Order: y = M x + biases + noises, clipped to +-range, rounded to the LSB.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..constants import G0
from ..errors import InputError

SENSORS = ("gyr", "acc", "mag")
UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": "uT"}

# Flicker floor of the Allan deviation is B * sqrt(2 ln 2 / pi) (IEEE 952).
_B_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)        # 0.6643
# A Gauss-Markov process of stationary sigma and correlation time T has an
# Allan deviation peaking at 0.6174 sigma for tau = 1.893 T (closed form,
# maximised numerically; checked against allantools).
_GM_PEAK = 0.6173642831444407
GM_PEAK_TAU = 1.892617680884225
DEFAULT_B_TAU = 100.0  # s, correlation time when a noise file gives none
BIAS_MODELS = ("flicker", "gm", "fft")
# "fft": exact 1/f noise shaped in the frequency domain (flat Allan floor at
# every tau, no correlation time); the Allan analysis simulates its fits so.
# Flicker approximation: equal-variance Gauss-Markov terms with log-spaced
# correlation times tau_c * 10^FLICKER_SPAN; their summed PSD is ~1/f over
# three decades, and the Allan deviation is flat within ~5 % for tau in
# FLICKER_FLAT * tau_c.
FLICKER_SPAN = np.linspace(-1.5, 1.5, 13)
FLICKER_FLAT = (10 ** -0.9, 10 ** 1.2)


def gm_avar(tau, T):
    """Allan variance of a unit-variance first-order Gauss-Markov process, correlation time T."""
    x = np.asarray(tau, float) / T
    return (2.0 / x) * (1.0 - (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x)) / (2.0 * x))


def _flicker_unit_adev() -> float:
    """Mean Allan deviation over the flat band of the 13-term sum with unit variances
    and tau_c = 1 (geometric mean, so the floor is centred within the ripple)."""
    taus = np.logspace(np.log10(FLICKER_FLAT[0]), np.log10(FLICKER_FLAT[1]), 50)
    av = sum(gm_avar(taus, 10 ** e) for e in FLICKER_SPAN)
    return float(np.exp(np.mean(np.log(np.sqrt(av)))))


_FLICKER_UNIT = _flicker_unit_adev()


def flicker_fft(n: int, rate: float, B: float, rng) -> np.ndarray:
    """1/f noise with two-sided PSD B^2 / (2 pi f): flat ADEV of sqrt(2 ln2 / pi) B."""
    m = 1 << int(math.ceil(math.log2(max(n, 2))))
    W = np.fft.rfft(rng.standard_normal(2 * m))
    f = np.fft.rfftfreq(2 * m, 1.0 / rate)
    H = np.zeros_like(f)
    H[1:] = B * np.sqrt(rate / (2 * math.pi * f[1:]))
    return np.fft.irfft(W * H, 2 * m)[:n]


def _vec3(x, name, nonneg=True):
    if x is None:
        return None
    try:
        a = np.broadcast_to(np.asarray(x, float), (3,)).copy()
    except (ValueError, TypeError):
        raise InputError(f"{name}: expected a number or three numbers, got {x!r}") from None
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: values must be finite, got {x!r}")
    if nonneg and np.any(a < 0):
        raise InputError(f"{name}: values must be >= 0, got {x!r}")
    return a


@dataclass
class SensorModel:
    """One 3-axis sensor's errors; None (or 0) switches a term off."""
    white: np.ndarray | None = None            # N, unit/sqrt(Hz)
    random_walk: np.ndarray | None = None      # K, unit/s/sqrt(Hz)
    bias: np.ndarray | None = None             # constant bias (hard iron for mag), unit
    turn_on: np.ndarray | None = None          # sigma of a bias drawn once per run, unit
    bias_instability: np.ndarray | None = None  # B, unit
    bias_tau: np.ndarray | float = DEFAULT_B_TAU  # s, (centre) Gauss-Markov correlation time
    bias_model: str = "flicker"                # "flicker" (flat B floor) or "gm" (one term)
    quant_noise: np.ndarray | None = None      # Q, unit*s
    rate_ramp: np.ndarray | None = None        # R, unit/s^2
    matrix: np.ndarray | None = None           # 3x3 on the true signal (soft iron for mag)
    lsb: np.ndarray | None = None              # output resolution, unit
    range: np.ndarray | None = None            # saturation +-range, unit
    # True: `white` is the total white density of the output, so the white
    # part is reduced by the LSB rounding noise (lsb^2/12 per sample) that the
    # output quantisation adds. The paper's Table values are measured on the
    # quantised chip output, hence True for the defaults.
    white_includes_lsb: bool = False

    def __post_init__(self):
        for name in ("white", "random_walk", "bias_instability", "quant_noise", "lsb",
                     "range", "turn_on"):
            setattr(self, name, _vec3(getattr(self, name), name))
        self.bias = _vec3(self.bias, "bias", nonneg=False)
        self.rate_ramp = _vec3(self.rate_ramp, "rate_ramp", nonneg=False)
        self.bias_tau = _vec3(self.bias_tau, "bias_tau")
        if np.any(self.bias_tau <= 0):
            raise InputError("bias_tau must be > 0 s")
        if self.bias_model not in BIAS_MODELS:
            raise InputError(f"bias_model must be one of {', '.join(BIAS_MODELS)}, "
                             f"got {self.bias_model!r}")
        if self.lsb is not None and np.any(self.lsb <= 0):
            raise InputError("lsb must be > 0")
        if self.range is not None and np.any(self.range <= 0):
            raise InputError("range must be > 0")
        if self.matrix is not None:
            m = np.asarray(self.matrix, float)
            if m.size != 9 or not np.all(np.isfinite(m)):
                raise InputError("matrix (soft iron) must be 9 finite numbers (3x3, row-major)")
            self.matrix = m.reshape(3, 3)

    def white_sigma(self, rate: float) -> np.ndarray:
        """Per-sample sigma of the white part actually added at this rate."""
        if self.white is None:
            return np.zeros(3)
        var = self.white ** 2 * rate
        if self.white_includes_lsb and self.lsb is not None:
            var = np.maximum(var - self.lsb ** 2 / 12.0, 0.0)
        return np.sqrt(var)

    def gm_terms(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """[(sigma, tau_c)] of the Gauss-Markov terms realising B: one term whose
        Allan peak touches the floor B sqrt(2 ln2 / pi), or the flicker set whose
        flat band sits on it."""
        if self.bias_instability is None:
            return []
        floor = self.bias_instability * _B_FLOOR
        if self.bias_model == "gm":
            return [(floor / _GM_PEAK, self.bias_tau)]
        sig = floor / _FLICKER_UNIT
        return [(sig, self.bias_tau * 10 ** e) for e in FLICKER_SPAN]

    def describe(self) -> dict:
        d = {}
        for k, v in asdict(self).items():
            d[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return d

    def ideal(self) -> "SensorModel":
        """Same deterministic distortion (matrix, constant bias), no noise, no rounding."""
        return SensorModel(bias=self.bias, matrix=self.matrix)

    def apply(self, x: np.ndarray, rate: float, rng: np.random.Generator,
              t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Measured signal from the true one (N, 3). Returns (y, bias) where
        bias (N, 3) is the total additive bias (constant + turn-on + random
        walk + Gauss-Markov + ramp) - the truth a bias-estimating filter aims at."""
        n = len(x)
        dt = 1.0 / rate
        y = x @ self.matrix.T if self.matrix is not None else x.copy()
        bias = np.zeros((n, 3))
        # Draw order is fixed so a seed always gives the same run.
        if self.bias is not None:
            bias += self.bias
        if self.turn_on is not None:
            bias += rng.standard_normal(3) * self.turn_on
        if self.random_walk is not None and np.any(self.random_walk > 0):
            # b_k = b_{k-1} + K sqrt(dt) w_k, starting from 0 at sample 0
            inc = rng.standard_normal((n, 3)) * (self.random_walk * math.sqrt(dt))
            inc[0] = 0.0
            bias += np.cumsum(inc, axis=0)
        if self.bias_model == "fft" and self.bias_instability is not None:
            for i in range(3):
                if self.bias_instability[i] > 0:
                    bias[:, i] += flicker_fft(n, rate, self.bias_instability[i], rng)
        elif self.bias_instability is not None and np.any(self.bias_instability > 0):
            from scipy.signal import lfilter   # here: scipy.signal costs ~1 s to import
            for sig, tau_c in self.gm_terms():        # 1 or 13 terms; lfilter loops samples in C
                phi = np.exp(-dt / tau_c)
                w = rng.standard_normal((n, 3)) * (sig * np.sqrt(1.0 - phi ** 2))
                b0 = rng.standard_normal(3) * sig      # start in the stationary distribution
                for i in range(3):
                    bias[:, i] += lfilter([1.0], [1.0, -phi[i]], w[:, i], zi=[phi[i] * b0[i]])[0]
        if self.rate_ramp is not None and np.any(self.rate_ramp != 0):
            tt = np.arange(n) * dt if t is None else t - t[0]
            bias += tt[:, None] * self.rate_ramp
        y += bias
        sw = self.white_sigma(rate)
        if np.any(sw > 0):
            y += rng.standard_normal((n, 3)) * sw
        if self.quant_noise is not None and np.any(self.quant_noise > 0):
            # Quantised integral: the "angle" error e_k is white, uniform, with
            # variance Q^2 (step Q sqrt(12)); the rate output carries its first
            # difference / dt, whose Allan variance is 3 Q^2 / tau^2.
            step = self.quant_noise * math.sqrt(12.0)
            e = (rng.random((n + 1, 3)) - 0.5) * step
            y += np.diff(e, axis=0) * rate
        if self.range is not None:
            np.clip(y, -self.range, self.range, out=y)
        if self.lsb is not None:
            y = np.round(y / self.lsb) * self.lsb + 0.0   # + 0.0: no "-0" in the CSV
        return y, bias


@dataclass
class SensorSet:
    gyr: SensorModel = field(default_factory=SensorModel)
    acc: SensorModel = field(default_factory=SensorModel)
    mag: SensorModel = field(default_factory=SensorModel)
    source: str = "custom"

    def __getitem__(self, name: str) -> SensorModel:
        return getattr(self, name)

    def describe(self) -> dict:
        return {"source": self.source, **{s: self[s].describe() for s in SENSORS}}


# ---------------------------------------------------------------- defaults
PAPER_RATE = 50.0  # Hz, rate of the paper's 4 h static recording (Tables 1-2)

# Paper, Table 1 (accelerometer) and Table 2 (gyro): per-sample sigma of the
# white noise and of the white noise driving the random walk, at 50 Hz.
# No random walk was identified on the accelerometer's x axis.
PAPER_ACC_SIGMA_WN = np.array([2.538e-2, 2.948e-2, 3.544e-2])    # m/s^2
PAPER_ACC_SIGMA_RW = np.array([0.0, 2.228e-4, 7.729e-4])         # m/s^2
PAPER_GYR_SIGMA_WN = np.array([1.121e-3, 1.046e-3, 9.539e-4])    # rad/s
PAPER_GYR_SIGMA_RW = np.array([3.873e-5, 8.669e-5, 1.019e-5])    # rad/s
# HMC5883L datasheet: noise floor 2 mG = 0.2 uT (one standard deviation,
# gain 1.3 Ga, no averaging); taken as the per-sample sigma at 50 Hz.
HMC5883L_SIGMA_WN = np.full(3, 0.2)                              # uT

# SEN-10724 (SparkFun 9DOF Sensor Stick) chips, datasheet resolutions/ranges.
ADXL345_LSB = 3.9e-3 * G0          # full resolution: 3.9 mg/LSB
ADXL345_RANGE = 16.0 * G0          # +-16 g
ITG3200_LSB = math.radians(1.0 / 14.375)   # 14.375 LSB per deg/s
ITG3200_RANGE = math.radians(2000.0)       # +-2000 deg/s
HMC5883L_LSB = 100.0 / 1090.0      # 1090 LSB/G at +-1.3 Ga, 1 G = 100 uT
HMC5883L_RANGE = 130.0             # +-1.3 Ga in uT


def density_from_sigma(sigma_wn, rate):
    """Paper-style per-sample white sigma -> density N = sigma / sqrt(rate)."""
    return np.asarray(sigma_wn, float) / math.sqrt(rate)


def rw_from_sigma(sigma_rw, rate):
    """Per-sample random-walk driving sigma -> K = sigma * sqrt(rate)."""
    return np.asarray(sigma_rw, float) * math.sqrt(rate)


def paper_sensors() -> SensorSet:
    """Defaults: Tables 1-2 of the paper (as densities) and the chips' LSB and range."""
    gyr = SensorModel(white=density_from_sigma(PAPER_GYR_SIGMA_WN, PAPER_RATE),
                      random_walk=rw_from_sigma(PAPER_GYR_SIGMA_RW, PAPER_RATE),
                      lsb=ITG3200_LSB, range=ITG3200_RANGE, white_includes_lsb=True)
    acc = SensorModel(white=density_from_sigma(PAPER_ACC_SIGMA_WN, PAPER_RATE),
                      random_walk=rw_from_sigma(PAPER_ACC_SIGMA_RW, PAPER_RATE),
                      lsb=ADXL345_LSB, range=ADXL345_RANGE, white_includes_lsb=True)
    mag = SensorModel(white=density_from_sigma(HMC5883L_SIGMA_WN, PAPER_RATE),
                      lsb=HMC5883L_LSB, range=HMC5883L_RANGE, white_includes_lsb=True)
    return SensorSet(gyr, acc, mag, source="paper")


def ideal_sensors() -> SensorSet:
    return SensorSet(source="none")


# ---------------------------------------------------------------- noise files
def _term(d: dict, key: str, where: str):
    """One [3] entry of a noise file; null (whole or per axis) means not significant."""
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v] * 3
    if not isinstance(v, list) or len(v) != 3:
        raise InputError(f"{where}.{key}: expected a list of 3 numbers or null, got {v!r}")
    out = []
    for x in v:
        if x is None:
            out.append(0.0)
        elif isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x):
            out.append(float(x))
        else:
            raise InputError(f"{where}.{key}: {x!r} is not a finite number")
    if key != "R" and any(x < 0 for x in out):
        raise InputError(f"{where}.{key}: noise coefficients must be >= 0, got {v!r}")
    return np.array(out) if any(x != 0 for x in out) else None


def sensors_from_noise(doc, keep: SensorSet | None = None) -> SensorSet:
    """SensorSet from a noise document written by `strapdown allan` (dict,
    JSON text path). Continuous-time terms N, K, B (+ B_tau, default 100 s),
    Q, R per sensor; null terms are skipped. A sensor absent from the file
    keeps its model in `keep` (default: the paper's). The chips' ranges are
    kept; their LSB rounding is not added, since identified N already holds it."""
    src = "noise file"
    if isinstance(doc, (str, Path)):
        from ..io.jsonfile import read_json
        src = str(doc)
        doc = read_json(doc, "noise file")
    if not isinstance(doc, dict):
        raise InputError(f"noise file {src}: expected a JSON object with gyr/acc/mag entries")
    found = [s for s in SENSORS if s in doc]
    if not found:
        raise InputError(f"noise file {src}: none of the keys gyr, acc, mag found")
    keep = keep or paper_sensors()
    models = {}
    for s in SENSORS:
        d = doc.get(s)
        if s not in doc:
            models[s] = keep[s]
            continue
        if d is None:
            models[s] = SensorModel(range=keep[s].range)
            continue
        if not isinstance(d, dict):
            raise InputError(f"noise file {src}: '{s}' must be an object with N, K, B, Q, R")
        tau = d.get("B_tau", doc.get("B_tau"))
        tau = DEFAULT_B_TAU if tau is None else tau
        if isinstance(tau, list):
            tau = [DEFAULT_B_TAU if x is None else x for x in tau]
        model = d.get("B_model", doc.get("B_model", "flicker"))
        try:
            models[s] = SensorModel(white=_term(d, "N", s), random_walk=_term(d, "K", s),
                                    bias_instability=_term(d, "B", s), bias_tau=tau,
                                    bias_model=model,
                                    quant_noise=_term(d, "Q", s), rate_ramp=_term(d, "R", s),
                                    range=keep[s].range)
        except InputError as e:
            raise InputError(f"noise file {src}: {s}: {e}") from None
    return SensorSet(models["gyr"], models["acc"], models["mag"], source=src)


def with_overrides(sensors: SensorSet, **kw) -> SensorSet:
    """Copy of `sensors` with {sensor}_{field}=value replacements, e.g. gyr_bias=[...]."""
    parts = {s: sensors[s] for s in SENSORS}
    for key, value in kw.items():
        if value is None:
            continue
        s, _, name = key.partition("_")
        parts[s] = replace(parts[s], **{name: value})
    return SensorSet(parts["gyr"], parts["acc"], parts["mag"], source=sensors.source)
