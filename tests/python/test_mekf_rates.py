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


# Measured (seed 1, total RMSE after 10 s, deg): 0.38 at 40 Hz, 0.36 at 100 Hz and 285.7 Hz,
# 0.40 at 1 kHz, rest found in 70 % of the samples at every rate. With the rest test on each
# sample at 1 kHz (SD_MEKF_REST_BLOCK 0, as on the Uno) no rest is found and the error is 0.73:
# both checks fail.
@pytest.mark.parametrize("rate", [40.0, 100.0, 285.7, 1000.0])
def test_accurate_at_board_and_fast_rates(rate):
    rec = simulate("paper", rate=rate, duration=120, seed=1)
    r = strapdown.estimate(rec.gyr, rec.acc, rec.mag, t=_jittered(rec, 1), frame=rec.frame,
                           mag_ref=rec.meta["mag_ref"], return_state=True)
    k = rec.t > rec.t[0] + 10
    e = ev.rmse(r.q[k], rec.q_ref[k])
    assert e["nan_skipped"] == 0
    assert e["total_rmse_deg"] < 0.6, e
    rest = r.flag("rest").mean()
    assert rest > 0.6, rest
