"""mekf with its defaults at every rate from 40 Hz to 1 kHz (docs/filters.md, design goal 5):
the paper's motion through the simulated SEN-10724 (its noise densities, so the noise per
sample grows with the rate), sample times with a board's jitter."""
import numpy as np
import pytest

import strapdown
from strapdown.analysis import evaluate as ev
from strapdown.sensors.simulator import simulate


def _jittered(rec, seed):
    """Each sample stamped up to 10 % of a step early or late (a board's timer and its
    interrupt latency); the samples themselves are what the sensor delivered on the grid."""
    dt = np.median(np.diff(rec.t))
    rng = np.random.default_rng(seed)
    return rec.t + rng.uniform(-0.1, 0.1, len(rec.t)) * dt


# measured (seed 1, total RMSE after 10 s, deg): 40 Hz 0.38, 100 Hz 0.36, 285.7 Hz 0.36,
# 1 kHz 0.73 (no rest is detected there: docs/filters.md, "Known limits")
@pytest.mark.parametrize("rate, bound", [(40.0, 0.6), (100.0, 0.6), (285.7, 0.6), (1000.0, 1.0)])
def test_accurate_at_board_and_fast_rates(rate, bound):
    rec = simulate("paper", rate=rate, duration=120, seed=1)
    q = strapdown.estimate(rec.gyr, rec.acc, rec.mag, t=_jittered(rec, 1), frame=rec.frame,
                           mag_ref=rec.meta["mag_ref"])
    k = rec.t > rec.t[0] + 10
    r = ev.rmse(q[k], rec.q_ref[k])
    assert r["nan_skipped"] == 0
    assert r["total_rmse_deg"] < bound, r
