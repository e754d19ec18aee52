"""`strapdown.sensors.simulate`: a truth trajectory plus modelled sensors,
returned as a Recording with q_ref truth (docs/sensors.md)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..duration import parse_duration  # noqa: F401  (re-exported)
from ..errors import InputError
from ..frames import check_frame, ned_to_frame
from ..recording import Recording
from . import trajectory as tr
from .sensor_models import (SENSORS, SensorSet, ideal_sensors, paper_sensors, sensors_from_noise,
                            with_overrides)

PROFILES = ("paper", "static", "random")

# WMM2015 (out-of-cycle release WMM2015v2) main field at the paper's place
# and date: Santo Andre, SP, Brazil, lat -23.66, lon -46.53, 0.76 km,
# 2015-09-13 (decimal year 2015.6986). Computed once with pygeomag 1.1
# (GeoMag("wmm/WMM_2015v2.COF").calculate): X 17014.06, Y -6554.04,
# Z -13876.84 nT (declination -21.07 deg, inclination -37.27 deg, F 22912.9 nT).
PAPER_MAG_REF_NED = (17.01406, -6.55404, -13.87684)   # uT, north, east, down

def _sensors(noise) -> SensorSet:
    if noise is None or (isinstance(noise, str) and noise.lower() == "paper"):
        return paper_sensors()
    if isinstance(noise, str) and noise.lower() in ("none", "clean", "ideal"):
        return ideal_sensors()
    if isinstance(noise, SensorSet):
        return noise
    if isinstance(noise, (str, Path, dict)):
        return sensors_from_noise(noise)
    raise InputError(f"noise: expected None, 'paper', 'none', a SensorSet, a dict or a JSON path, "
                     f"got {type(noise).__name__}")


def simulate(profile: str = "paper", rate: float = 40.0, duration=None, seed: int = 0, noise=None,
             frame: str = "ned", mag_ref=None, *, attitude=(0.0, 0.0, 0.0), lin_acc: float = 0.0,
             gyr_bias=None, acc_bias=None, hard_iron=None, soft_iron=None) -> Recording:
    """Simulates an IMU log with truth.

    profile   'paper' (the paper's test, ~60 s by default), 'static' (at rest at
              `attitude` = roll, pitch, yaw degrees; default 60 s) or 'random'
              (smooth random rotations, optional `lin_acc` m/s^2 RMS translation).
    rate      Hz. duration: seconds or a string like '4h', '90s', '30min'.
    noise     None/'paper' (Tables 1-2 and the SEN-10724 chips), 'none' (ideal
              sensors), a SensorSet, or an allan noise document (dict or JSON path).
    frame     'ned' or 'enu': q_ref is body -> that frame; profile Euler angles are
              relative to it.
    mag_ref   [N, E, D] uT (default: WMM at the paper's site and date).
    gyr_bias, acc_bias: constant biases; hard_iron (uT) / soft_iron (3x3): magnetometer.
    Returns a Recording (t, gyr, acc, mag, q_ref, frame, meta with the parameters
    and the true additive biases under meta['bias'])."""
    if profile not in PROFILES:
        raise InputError(f"unknown profile {profile!r} (use {', '.join(PROFILES)})")
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        raise InputError(f"rate must be a number, got {rate!r}") from None
    if not math.isfinite(rate) or rate <= 0:
        raise InputError(f"rate must be > 0 Hz, got {rate}")
    frame = check_frame(frame)
    if duration is None:
        duration = tr.paper_duration() if profile == "paper" else 60.0
    duration = parse_duration(duration)
    n = int(round(duration * rate))
    if n < 2:
        raise InputError(f"duration {duration:g} s at {rate:g} Hz gives fewer than 2 samples")
    if n > 200_000_000:
        raise InputError(f"{n} samples is too many for memory (limit 2e8)")
    field = "given"
    if mag_ref is None:
        mag_ref = PAPER_MAG_REF_NED
        field = "WMM2015 at lat -23.66, lon -46.53, 0.76 km, 2015-09-13 (the paper's place and date)"
    mag_ref_ned = np.asarray(mag_ref, float).reshape(-1)
    if mag_ref_ned.shape != (3,) or not np.all(np.isfinite(mag_ref_ned)) \
            or not np.linalg.norm(mag_ref_ned) > 0:
        raise InputError("mag_ref must be three finite numbers N E D (uT), not all zero")
    try:
        seed = int(seed)
    except (TypeError, ValueError):
        raise InputError(f"seed must be an integer, got {seed!r}") from None
    if seed < 0:
        raise InputError(f"seed must be >= 0, got {seed}")

    try:
        attitude = [float(a) for a in attitude]
        lin_acc = float(lin_acc)
    except (TypeError, ValueError):
        raise InputError("attitude must be three numbers (deg) and lin_acc a number (m/s^2)") from None
    if len(attitude) != 3 or not all(map(math.isfinite, attitude)):
        raise InputError(f"attitude must be three finite numbers roll pitch yaw (deg), got {attitude}")
    if not math.isfinite(lin_acc) or lin_acc < 0:
        raise InputError(f"lin_acc must be a finite number >= 0 (m/s^2), got {lin_acc}")

    if soft_iron is not None:
        m = np.asarray(soft_iron, float)
        if m.size != 9 or not np.all(np.isfinite(m)) or abs(np.linalg.det(m.reshape(3, 3))) < 1e-12:
            raise InputError("soft_iron must be 9 finite numbers (3x3, row-major) of a non-singular matrix")
    sensors = _sensors(noise)
    sensors = with_overrides(sensors, gyr_bias=gyr_bias, acc_bias=acc_bias, mag_bias=hard_iron,
                             mag_matrix=soft_iron)

    # Independent streams: the trajectory and each sensor draw from their own
    # child generator, so changing one model leaves the others' noise unchanged.
    ss = np.random.SeedSequence(seed)
    rng_traj, *rng_sens = [np.random.default_rng(s) for s in ss.spawn(4)]

    t = np.arange(n) / rate
    if profile == "paper":
        traj = tr.paper(t)
    elif profile == "static":
        traj = tr.static(t, attitude)
    else:
        traj = tr.random(t, rng_traj, lin_acc=lin_acc)

    m_nav = ned_to_frame(mag_ref_ned, frame)
    true = {"gyr": tr.body_rates(t, traj.q),
            "acc": tr.specific_force(traj.q, traj.a_nav, frame),
            "mag": tr.rotate_to_body(traj.q, m_nav)}
    out, bias = {}, {}
    for s, rng in zip(SENSORS, rng_sens):
        out[s], bias[s] = sensors[s].apply(true[s], rate, rng, t)

    q = traj.q * np.where(traj.q[:, :1] < 0, -1.0, 1.0)     # w >= 0 as the C core returns
    meta = {"source": "strapdown simulate", "profile": profile, "rate": rate, "duration": duration,
            "seed": seed, "frame": frame, "g": tr.G0, "mag_ref_ned": mag_ref_ned.tolist(),
            "mag_ref": m_nav.tolist(), "field": field, "attitude_deg": attitude,
            "lin_acc": lin_acc, "segments": traj.segments, "sensors": sensors.describe(),
            "bias": bias, "a_nav": traj.a_nav}
    return Recording(t, out["gyr"], out["acc"], out["mag"], q, None, frame, meta)
