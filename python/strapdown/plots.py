"""Figures of attitude results, in the layout of the paper's Fig. 3 and 4."""
from __future__ import annotations

import numpy as np

from .io.atomic import atomic_path, figure_path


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


def wrap_deg(a):
    """Angle(s) into [-180, 180)."""
    return (np.asarray(a, float) + 180.0) % 360.0 - 180.0


def near_reference(y: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """y drawn as ref + wrap(y - ref): every line unwrapped the same way, so lines
    that agree are drawn together (not 360 deg apart); where ref is NaN, y's own
    unwrapping."""
    own = unwrap_deg(y)
    out = ref + wrap_deg(np.asarray(y, float) - ref)
    return np.where(np.isfinite(ref), out, own)


# distinct colours for the filters (no grey: grey is the truth's)
COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan", "navy", "gold"]


def attitude_figure(t, euler_deg: dict[str, np.ndarray], path, truth_deg=None, zoom=None,
                    title="Attitude estimation", frame: str | None = None, reference: str | None = None):
    """Roll, pitch, yaw of every filter over time (Fig. 3) beside a zoomed window
    (Fig. 4). euler_deg maps filter name -> (N, 3) [roll, pitch, yaw] degrees.
    Roll and yaw are unwrapped once, relative to the truth where there is one (else
    to the filter with the most samples), so every line is drawn the same way.
    frame ('ned'/'enu') and reference (e.g. "field 20.0, 0.0, 45.0 uT NED") go
    into the title. Returns the path written (.png added to a name without a suffix)."""
    plt = _mpl()
    path = figure_path(path)
    t = np.asarray(t, float)
    if zoom is None:  # a window of 1/8 of the record around its middle
        span = (t[-1] - t[0]) / 8 if len(t) > 1 else 1.0
        mid = t[0] + 0.55 * (t[-1] - t[0])
        zoom = (mid - span / 2, mid + span / 2)
    fig, axes = plt.subplots(3, 2, figsize=(13, 8), sharex="col",
                             gridspec_kw={"width_ratios": [2.2, 1]})
    series = {name: np.asarray(e, float) for name, e in euler_deg.items()}
    if truth_deg is not None:
        base = np.asarray(truth_deg, float)
    elif series:
        base = max(series.values(), key=lambda e: int(np.isfinite(e[:, 2]).sum()))
    else:
        base = np.full((len(t), 3), np.nan)
    ref = {i: unwrap_deg(base[:, i]) for i in (0, 2)}
    colour = dict(zip(series, COLOURS * (1 + len(series) // len(COLOURS))))
    sel = (t >= zoom[0]) & (t <= zoom[1])
    for i, label in enumerate(["roll", "pitch", "yaw"]):
        lines = [("truth", np.asarray(truth_deg, float))] if truth_deg is not None else []
        lines += list(series.items())
        for name, e in lines:
            y = near_reference(e[:, i], ref[i]) if i in ref else e[:, i]
            if name == "truth":
                style = dict(color="0.45", lw=2.6, alpha=0.6, zorder=1)
            else:
                style = dict(color=colour[name], lw=1.0, zorder=2)
            axes[i, 0].plot(t, y, label=name, **style)
            axes[i, 1].plot(t[sel], y[sel], label=name, **style)
        axes[i, 0].set_ylabel(f"{label} [deg]")
        axes[i, 1].set_ylabel(f"{label} [deg]")
        axes[i, 0].axvspan(zoom[0], zoom[1], color="0.93", zorder=0)
        for ax in axes[i]:
            ax.grid(True, alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.962), fontsize=9,
               ncol=min(10, len(labels)), frameon=False)
    sub = [p for p in (f"navigation frame {frame.upper()}" if frame else None, reference) if p]
    fig.suptitle(title + ("\n" + " | ".join(sub) if sub else ""), fontsize=11, y=0.995)
    axes[0, 1].set_title("close view", fontsize=10)
    axes[2, 0].set_xlabel("time [s]")
    axes[2, 1].set_xlabel("time [s]")
    fig.tight_layout(rect=(0, 0, 1, 0.945))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path
