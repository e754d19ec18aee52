"""Overlapping Allan deviation of rate data (the paper's eq. 12), computed by
the streaming C engine (src/sd_allan.c) with confidence intervals from
equivalent degrees of freedom.

    res = allan_deviation(gyr, rate=50.0)            # (N,) or (N, C)
    res.tau, res.adev, res.lo, res.hi, res.clusters

Same estimator as ``allantools.oadev(y, rate, data_type="freq", taus=...)``
(N - 2m + 1 terms per cluster m). For inputs too long to hold in memory use
:class:`AllanStream` (``push`` chunks, then ``result``).

Confidence intervals: chi-squared with the simple EDF approximations of NIST
SP 1065 Table 5 (Stein 1985 / Howe, Allan, Barnes 1981) for overlapping
ADEV, per tau and channel, for the power-law noise type given by ``alpha``
(white FM, alpha = 0, by default; the noise fit re-evaluates the intervals
with the dominant fitted term at each tau).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import special, stats

from ..errors import Fix, InputError

ONE_SIGMA = float(special.erf(1 / np.sqrt(2)))  # 0.6827
BLOCK = 8192           # rows per engine block (also the stride of coarse clusters)
BATCH = 32             # blocks folded at once (cache reuse between clusters)
DEFAULT_MEMORY = 96 * 2**20  # engine bytes: keeps a whole run (Python, numpy, scipy) under 256 MB
UNKNOWN_LENGTH_MAX_M = 2**27  # longest cluster planned for streams of unknown length


@dataclass
class AllanResult:
    tau: np.ndarray        # (T,) s
    adev: np.ndarray       # (T, C) Allan deviation, unit of the data
    lo: np.ndarray         # (T, C) lower bound of the confidence interval
    hi: np.ndarray         # (T, C) upper bound
    clusters: np.ndarray   # (T,) m, samples per cluster
    count: np.ndarray      # (T,) number of cluster differences averaged
    edf: np.ndarray        # (T, C) equivalent degrees of freedom
    stride: np.ndarray     # (T,) 1 = full overlap, else block-start stride
    rate: float
    samples: int
    columns: list = field(default_factory=list)
    ci: float = ONE_SIGMA

    def __repr__(self) -> str:
        # a summary, not every array
        t = f"{self.tau[0]:.3g} .. {self.tau[-1]:.3g} s" if len(self.tau) else "none"
        return (f"AllanResult({len(self.columns)} channels {self.columns}, {self.samples} samples "
                f"at {self.rate:g} Hz, {len(self.tau)} taus {t}, ci {self.ci:.3f})")

    @property
    def avar(self) -> np.ndarray:
        return self.adev ** 2

    def select(self, cols) -> "AllanResult":
        """Result restricted to some columns (names or indices)."""
        idx = [self.columns.index(c) if isinstance(c, str) else int(c) for c in cols]
        return AllanResult(self.tau, self.adev[:, idx], self.lo[:, idx], self.hi[:, idx],
                           self.clusters, self.count, self.edf[:, idx], self.stride, self.rate,
                           self.samples, [self.columns[i] for i in idx], self.ci)

    def with_alpha(self, alpha, ci: float | None = None) -> "AllanResult":
        """Same deviations, intervals recomputed for noise type alpha (scalar or (T, C))."""
        ci = self.ci if ci is None else ci
        edf = edf_simple(self.samples + 1, self.clusters[:, None], alpha)
        edf = np.broadcast_to(edf, self.adev.shape).copy()
        coarse = self.stride > 1
        edf[coarse] = np.minimum(edf[coarse], self.count[coarse, None])
        lo, hi = confidence(self.adev, edf, ci)
        return AllanResult(self.tau, self.adev, lo, hi, self.clusters, self.count, edf, self.stride,
                           self.rate, self.samples, list(self.columns), ci)


def edf_simple(n_phase, m, alpha) -> np.ndarray:
    """EDF of overlapping ADEV, NIST SP 1065 Table 5; n_phase = samples + 1
    (rate data integrated to phase), alpha = power-law exponent of the
    frequency PSD: 2 white PM, 1 flicker PM, 0 white FM, -1 flicker FM,
    -2 random-walk FM. Vectorised over m and alpha; at least 1."""
    N = float(n_phase)
    m = np.asarray(m, float)
    alpha = np.asarray(alpha)
    m, alpha = np.broadcast_arrays(m, alpha)
    out = np.empty(m.shape)
    with np.errstate(all="ignore"):
        wp = (N + 1) * (N - 2 * m) / (2 * (N - m))
        fp = np.exp(np.sqrt(np.abs(np.log((N - 1) / (2 * m)) * np.log((2 * m + 1) * (N - 1) / 4))))
        wf = (3 * (N - 1) / (2 * m) - 2 * (N - 2) / N) * (4 * m ** 2 / (4 * m ** 2 + 5))
        ff = np.where(m == 1, 2 * (N - 2) / (2.3 * N - 4.9), 5 * N ** 2 / (4 * m * (N + 3 * m)))
        rf = (N - 2) / (m * (N - 3) ** 2) * ((N - 1) ** 2 - 3 * m * (N - 1) + 4 * m ** 2)
    for a, v in ((2, wp), (1, fp), (0, wf), (-1, ff), (-2, rf)):
        sel = alpha == a
        out[sel] = v[sel]
    bad = ~np.isin(alpha, (2, 1, 0, -1, -2))
    out[bad] = wf[bad]
    return np.maximum(np.nan_to_num(out, nan=1.0), 1.0)


def check_ci(ci) -> float:
    if isinstance(ci, bool) or not (isinstance(ci, (int, float, np.floating)) and 0 < ci < 1):
        raise InputError(f"ci must be a probability between 0 and 1 (0.683: one sigma), got {ci!r}")
    return float(ci)


def confidence(adev, edf, ci: float = ONE_SIGMA):
    """Chi-squared interval of a deviation with edf degrees of freedom (SP 1065 eq. 45)."""
    p = (1 - check_ci(ci)) / 2
    var = np.asarray(adev, float) ** 2
    edf = np.broadcast_to(np.asarray(edf, float), var.shape)
    # the quantiles depend on the EDF only, shared by the channels: compute each once
    u, inv = np.unique(edf, return_inverse=True)
    up = stats.chi2.ppf(1 - p, u)[inv].reshape(edf.shape)
    down = stats.chi2.ppf(p, u)[inv].reshape(edf.shape)
    return np.sqrt(edf * var / up), np.sqrt(edf * var / down)


def tau_grid(n: int | None, rate: float, taus="octave", max_tau: float | None = None) -> np.ndarray:
    """Cluster sizes m (ascending ints) for `taus`: "octave" (m = 2^k), K or
    "K" (K per decade, e.g. 20), or explicit taus in s. n = samples (None:
    unknown length, streams); clusters need 2m + 1 <= n."""
    if rate is None or not np.isfinite(rate) or rate <= 0:
        raise InputError("a positive sample rate is needed", Fix("rate", "HZ"))
    m_cap = (n - 1) // 2 if n is not None else UNKNOWN_LENGTH_MAX_M
    if max_tau is not None:
        if not np.isfinite(max_tau) or max_tau <= 0:
            raise InputError(f"max tau must be positive, got {max_tau}")
        m_cap = min(m_cap, int(np.floor(max_tau * rate + 1e-9)))
    if n is not None and n < 3:
        raise InputError(f"too few samples for an Allan variance: {n} (need at least 3)")
    explicit = False
    if isinstance(taus, str) and taus == "octave":
        m = 2 ** np.arange(0, int(np.log2(max(m_cap, 1))) + 1)
    elif isinstance(taus, (int, np.integer)) or (isinstance(taus, str) and taus.isdigit()):
        k = int(taus)
        if k < 1:
            raise InputError(f"points per decade must be >= 1, got {k}")
        top = np.log10(max(m_cap, 1))
        m = np.unique(np.round(10 ** np.linspace(0, top, int(np.floor(top * k)) + 1)).astype(np.int64))
        m = m[m <= m_cap]
    elif isinstance(taus, str):
        raise InputError(f"unknown tau grid {taus!r}: use 'octave', a number per decade, or values in s")
    else:
        t = np.atleast_1d(np.asarray(taus, float))
        if t.size == 0 or not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise InputError("explicit taus must be positive finite values in s")
        m = np.unique(np.maximum(np.round(t * rate), 1).astype(np.int64))
        explicit = True
        too_long = m[m > m_cap]
        if too_long.size:
            need = 2 * int(too_long[0]) + 1
            raise InputError(f"too few samples for tau = {too_long[0] / rate:g} s: needs {need} samples"
                             + (f", have {n}" if n is not None else "") +
                             (f" (max tau {max_tau:g} s)" if max_tau is not None else ""))
    m = np.asarray(m, np.int64)
    m = m[(m >= 1) & (m <= m_cap)]
    if m.size == 0:
        raise InputError("too few samples for any tau" + (f" ({n} samples)" if n is not None else "")
                         + ("" if explicit else " (need at least 3)"))
    return m


def plan(channels: int, m: np.ndarray, memory: int = DEFAULT_MEMORY, block: int = BLOCK,
         batch: int = BATCH):
    """Fits the grid to a memory budget: clusters up to fine_max keep the
    full overlap; longer ones are rounded to a multiple of the block and use
    block-start stride. Returns (m, fine_max)."""
    m = np.asarray(m, np.int64)
    row_bytes = channels * 8
    # coarse clusters only need block-start sums: 2 m / block * 16 B per channel
    coarse = (2 * int(m[-1]) // block + 2 + batch) * channels * 16
    ring_rows = max((memory - coarse) // row_bytes, 0)
    fine_max = max((ring_rows // block - 2 - batch) * block // 2, 0)
    if int(m[-1]) <= fine_max:
        return m, int(m[-1])
    fine = m[m <= fine_max]
    coarse_m = m[m > fine_max]
    coarse_m = np.maximum(np.round(coarse_m / block), 1).astype(np.int64) * block
    coarse_m = coarse_m[coarse_m > (fine[-1] if fine.size else 0)]
    m = np.unique(np.concatenate([fine, coarse_m]))
    return m, int(fine[-1]) if fine.size else 0


MAX_CHANNELS = 1024  # an IMU log has a few dozen at most; more is a transposed array


class AllanStream:
    """Push (n, C) chunks, then `result()`: memory bounded by the longest
    cluster (and `memory`), never by the record length."""

    def __init__(self, channels: int, rate: float, taus="octave", max_tau: float | None = None,
                 n: int | None = None, columns=None, memory: int = DEFAULT_MEMORY, threads: int = 1):
        from .. import _core64 as core

        if channels < 1:
            raise InputError("no channels to analyse")
        if channels > MAX_CHANNELS:
            raise InputError(f"{channels} channels: more than {MAX_CHANNELS} (rows are samples, "
                             f"columns channels: is the data transposed?)")
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)):
            raise InputError(f"rate must be a number of Hz, got {rate!r}")
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
            raise InputError(f"threads must be a whole number >= 1, got {threads!r}")
        self.rate = float(rate)
        self.channels = int(channels)
        self.columns = list(columns) if columns is not None else [f"ch{i}" for i in range(channels)]
        if len(self.columns) != self.channels:
            raise InputError(f"{len(self.columns)} column names for {self.channels} channels")
        self.explicit = not (isinstance(taus, str) or isinstance(taus, (int, np.integer)))
        m = tau_grid(n, rate, taus, max_tau)
        # short records: fewer blocks per fold, so the buffers stay small
        batch = BATCH if n is None else int(min(BATCH, max(1, n // BLOCK)))
        self.m, self.fine_max = plan(self.channels, m, memory, batch=batch)
        self._engine = core.Allan(self.channels, [int(v) for v in self.m], BLOCK, self.fine_max, batch,
                                  int(threads))
        self._rows = 0

    @property
    def samples(self) -> int:
        return self._rows

    @property
    def mem_bytes(self) -> int:
        return int(self._engine.mem_bytes)

    def push(self, chunk, lines=None) -> None:
        """Adds (n, C) samples; `lines`, the rows' file lines (a CSV's), name a bad
        value's row in the error (else its 0-based sample index)."""
        x = np.asarray(chunk, dtype=np.float64)
        if x.ndim == 1:
            x = x[:, None] if self.channels == 1 else x[None, :]
        if x.ndim != 2 or x.shape[1] != self.channels:
            raise InputError(f"chunk of shape {np.shape(chunk)} for {self.channels} channels")
        if x.shape[0] == 0:
            return
        try:
            self._engine.push(np.ascontiguousarray(x))  # checks every value (state kept on error)
        except ValueError:
            bad = ~np.isfinite(x)
            if not bad.any():
                raise
            r, c = np.argwhere(bad)[0]
            at = f"line {lines[r]}" if lines is not None else f"sample {self._rows + r}"
            raise InputError(f"non-finite value ({x[r, c]}) in {self.columns[c]} at {at}: "
                             f"remove or fill gaps before an Allan analysis") from None
        self._rows += x.shape[0]

    def result(self, ci: float = ONE_SIGMA, alpha=0) -> AllanResult:
        n = self._rows
        if n < 3:
            raise InputError(f"too few samples for an Allan variance: {n} (need at least 3)")
        sumsq, avar, count = self._engine.result()
        stride = np.where(self.m <= self.fine_max, 1, BLOCK)
        keep = count >= 2
        if self.explicit and not keep.all():
            t = self.m[~keep][0] / self.rate
            raise InputError(f"too few samples for tau = {t:g} s: needs {2 * self.m[~keep][0] + 1}, have {n}")
        if not keep.any():
            raise InputError(f"too few samples for any tau ({n} samples)")
        const = np.all(sumsq[keep] == 0, axis=0)
        if const.any():
            names = ", ".join(c for c, k in zip(self.columns, const) if k)
            fix = None
            if not const.all():  # the others can still be analysed
                rest = ",".join(c for c, k in zip(self.columns, const) if not k)
                fix = Fix("columns", rest, "leave it out with")
            raise InputError(f"constant channel ({names}): no noise to analyse", fix)
        m = self.m[keep]
        adev = np.sqrt(avar[keep])
        edf = np.broadcast_to(edf_simple(n + 1, m[:, None], alpha), adev.shape).copy()
        # block-stride clusters average fewer differences: never more EDF than terms
        coarse = stride[keep] > 1
        edf[coarse] = np.minimum(edf[coarse], count[keep][coarse, None])
        lo, hi = confidence(adev, edf, ci)
        return AllanResult(m / self.rate, adev, lo, hi, m, count[keep].astype(np.int64), edf,
                           stride[keep], self.rate, n, list(self.columns), ci)


def allan_deviation(data, rate, taus="octave", max_tau=None, *, columns=None, ci: float = ONE_SIGMA,
                    memory: int = DEFAULT_MEMORY, threads: int = 1) -> AllanResult:
    """Overlapping Allan deviation of rate data (N,) or (N, C) sampled at `rate` Hz.

    taus: "octave" (default), K points per decade (int or "20"), or explicit
    taus in s; max_tau: longest tau in s. Returns an AllanResult with .tau
    (T,), .adev (T, C), .lo/.hi (T, C) confidence bounds (1 sigma by default),
    .clusters (T,) samples per cluster. A 1-D input gives C = 1.
    """
    check_ci(ci)  # before the work, not after it
    x = np.asarray(data)
    if x.dtype.kind not in "fiu":
        raise InputError(f"numeric data expected, got dtype {x.dtype}")
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] < 1:
        raise InputError(f"data must be (N,) or (N, C), got shape {np.shape(data)}")
    if x.shape[1] > x.shape[0]:
        # (channels, samples) is the usual slip: refused before any allocation
        raise InputError(f"data has shape {x.shape}: more channels than samples; rows are "
                         f"samples, columns channels (pass data.T)")
    s = AllanStream(x.shape[1], rate, taus, max_tau, n=x.shape[0], columns=columns, memory=memory,
                    threads=threads)
    step = 1 << 20
    for i in range(0, x.shape[0], step):
        s.push(x[i:i + step])
    return s.result(ci)
