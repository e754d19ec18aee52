"""Figures of attitude results, in the layout of the paper's Fig. 3 and 4."""
from __future__ import annotations

import numpy as np

from .io.atomic import atomic_path


def _mpl():
    import matplotlib
    matplotlib.use("Agg")  # files only; never needs a display
    import matplotlib.pyplot as plt
    return plt


def unwrap_deg(a: np.ndarray) -> np.ndarray:
    """Unwraps angle jumps of 360 deg, keeping NaN gaps."""
    out = np.array(a, float)
    ok = np.isfinite(out)
    out[ok] = np.degrees(np.unwrap(np.radians(out[ok])))
    return out


def attitude_figure(t, euler_deg: dict[str, np.ndarray], path, truth_deg=None, zoom=None,
                    title="Attitude estimation"):
    """Roll, pitch, yaw of every filter over time (Fig. 3) beside a zoomed window
    (Fig. 4). euler_deg maps filter name -> (N, 3) [roll, pitch, yaw] degrees."""
    plt = _mpl()
    t = np.asarray(t, float)
    if zoom is None:  # a window of 1/8 of the record around its middle
        span = (t[-1] - t[0]) / 8 if len(t) > 1 else 1.0
        mid = t[0] + 0.55 * (t[-1] - t[0])
        zoom = (mid - span / 2, mid + span / 2)
    fig, axes = plt.subplots(3, 2, figsize=(13, 8), sharex="col",
                             gridspec_kw={"width_ratios": [2.2, 1]})
    series = dict(euler_deg)
    if truth_deg is not None:
        series = {"truth": truth_deg, **series}
    sel = (t >= zoom[0]) & (t <= zoom[1])
    for i, label in enumerate(["roll", "pitch", "yaw"]):
        for name, e in series.items():
            y = unwrap_deg(e[:, i]) if label == "yaw" else e[:, i]
            style = dict(color="k", lw=2.2, alpha=0.35) if name == "truth" else dict(lw=1.0)
            axes[i, 0].plot(t, y, label=name, **style)
            axes[i, 1].plot(t[sel], y[sel], label=name, **style)
        axes[i, 0].set_ylabel(f"{label} [deg]")
        axes[i, 0].axvspan(zoom[0], zoom[1], color="0.9", zorder=0)
        for ax in axes[i]:
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8, ncol=2)
    axes[0, 0].set_title(title)
    axes[0, 1].set_title("close view")
    axes[2, 0].set_xlabel("time [s]")
    axes[2, 1].set_xlabel("time [s]")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
