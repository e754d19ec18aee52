"""The board's stream against the host: decoding a UART capture, the same C filter
run in float64 on the board's own samples and times, and the truth of the trajectory."""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..io import serial_protocol as sp


def decode(data: bytes):
    """(rows, decoder, converter) from a UART capture."""
    dec, conv = sp.Decoder(), sp.SampleConverter()
    rows = []
    for fr in dec.feed(data):
        r = conv.row(fr)
        if r is not None:
            rows.append(r)
    return rows, dec, conv


def quat_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of the rotation between two attitudes, per row (NaN where either is NaN)."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    d = np.clip(np.abs(np.sum(a * b, axis=1)), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(d))


def host_params(ack: dict) -> dict:
    """The board's filter parameters as overrides of the core's defaults (0 = default)."""
    p = {}
    if all(v > 0 for v in ack["gyr_noise"]):
        p["gyr_noise"] = list(ack["gyr_noise"])
    if all(v > 0 for v in ack["bias_rw"]):
        p["bias_rw"] = list(ack["bias_rw"])
    if ack["meas_var"] > 0:
        p["meas_var"] = [ack["meas_var"]] * 4
    for k in ("p0", "p0_bias"):
        if ack[k] > 0:
            p[k] = ack[k]
    return p


def host_run(mode: str, t, gyr, acc, mag, frame: str, mag_ref_ned, triad: str, params: dict):
    """float64 run of the same C filter on the board's samples and sample times."""
    from .. import attitude
    if mode not in attitude.FILTERS:
        import importlib
        importlib.import_module(f"strapdown.attitude.{mode}")  # registers itself
    inp, _ = attitude.prepare(gyr, acc, mag, t=t, frame=frame, mag_ref=mag_ref_ned,
                              precision="float64", triad=triad)
    return attitude.run(inp, [mode], {mode: params})[mode].q


def truth_at(rec, t: np.ndarray) -> np.ndarray | None:
    """Truth quaternion of the trajectory at times t (normalised linear interpolation)."""
    if rec.q_ref is None:
        return None
    q = np.array(rec.q_ref, float)
    # continuous hemisphere: flip where consecutive samples disagree, cumulatively
    flip = np.concatenate([[1.0], np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0)])
    q *= np.cumprod(flip)[:, None]
    out = np.column_stack([np.interp(t, rec.t, q[:, i]) for i in range(4)])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def board_samples(rec):
    """The trajectory as the harness needs it: the simulated chips always read a
    value, so a NaN sample of a sensor is the interpolation of its valid
    neighbours (counted), and a repeated time keeps its first row (counted)."""
    keep = np.concatenate([[True], np.diff(rec.t) > 0])
    t = rec.t[keep]
    if len(t) < 2:
        raise InputError(f"{rec.meta.get('source', 'trajectory')}: {len(t)} distinct sample time(s); "
                         f"the board needs at least 2")
    out, filled = {}, 0
    for k in ("gyr", "acc", "mag"):
        a = getattr(rec, k)[keep]
        ok = np.all(np.isfinite(a), axis=1)
        if not ok.any():
            raise InputError(f"{rec.meta.get('source', 'trajectory')}: no finite {k} sample")
        if not ok.all():
            a = np.column_stack([np.interp(t, t[ok], a[ok, i]) for i in range(3)])
        filled = max(filled, int((~ok).sum()))
        out[k] = a
    notes = []
    if filled:
        notes.append(f"{filled} sample(s) with NaN interpolated from their neighbours")
    if not keep.all():
        notes.append(f"{int((~keep).sum())} repeated timestamp(s) dropped")
    from ..recording import Recording
    q = None if rec.q_ref is None else rec.q_ref[keep]
    return Recording(t, out["gyr"], out["acc"], out["mag"], q, None, rec.frame, rec.meta), notes


def compare(rows, mode, frame, mag_ref_ned, triad, params, rec=None, t_off=0.0) -> dict:
    """Board vs host float64 (and vs truth when the trajectory has it)."""
    t = np.array([r["t"] for r in rows])
    gyr = np.array([r["gyr"] for r in rows])
    acc = np.array([r["acc"] for r in rows])
    mag = np.array([r["mag"] for r in rows])
    qb = np.array([r["q"] for r in rows])
    qh = host_run(mode, t, gyr, acc, mag, frame, mag_ref_ned, triad, params)
    ok = np.all(np.isfinite(qb), axis=1) & np.all(np.isfinite(qh), axis=1)
    if not ok.any():
        raise InputError("no sample with both an on-board and a host estimate")
    ang = quat_angle_deg(qb[ok], qh[ok])
    out = {"n": int(ok.sum()), "max_deg": float(ang.max()), "rms_deg": float(np.sqrt(np.mean(ang**2))),
           "angle_deg": ang, "t": t, "q_board": qb, "q_host": qh}
    if rec is not None:
        qt = truth_at(rec, t + t_off)
        if qt is not None:
            sel = ok & (t + t_off >= rec.t[0] + 1.0) & np.all(np.isfinite(qt), axis=1)
            if sel.any():
                e = quat_angle_deg(qb[sel], qt[sel])
                out.update(truth_rms_deg=float(np.sqrt(np.mean(e**2))), truth_max_deg=float(e.max()))
    return out
