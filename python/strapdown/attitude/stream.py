"""The filters over a log in chunks: the same runners as strapdown.attitude.run,
each keeping its C state between the chunks, so that the results are those of
one run over the whole log, bit for bit, in either precision (memory bounded by
the chunk, not the log).

    s = Stream(filters=["mekf"])
    for t, gyr, acc, mag in chunks:
        results = s.push(t, gyr, acc, mag)     # dict name -> Result for these rows

What prepare() decides once from the data (the reference field's dip from the
first second, whether there is a magnetometer) is decided on the first chunk
pushed: push at least the first second of the log first (Stream.first_block
says how much; the CLI buffers it).
"""
from __future__ import annotations

from .estimate import Inputs, Result, inputs_like, prepare, run


class Stream:
    def __init__(self, filters=None, params: dict | None = None, *, frame="ned", mag_ref=None,
                 precision="float64", triad="balanced"):
        self.filters, self.params = filters, params
        self._prep = dict(frame=frame, mag_ref=mag_ref, precision=precision, triad=triad)
        self.base: Inputs | None = None   # references and precision of the log
        self.info: dict = {}
        self.states: dict = {}
        self._t0 = None
        self._t_last = None                # the previous chunk's last time, core precision

    first_block = 1.0  # s: prepare() looks at the first second (mag_ref_from_rest)

    def start(self, t, gyr, acc, mag) -> Inputs:
        """prepare() on the first chunk; returns its inputs (push runs them)."""
        inp, info = prepare(gyr, acc, mag, t=t, **self._prep)
        return self.begin(inp, t[0], info)

    def begin(self, inp: Inputs, t0: float, info: dict | None = None) -> Inputs:
        """Starts on inputs prepared elsewhere (prepare() of the first chunk, whose
        first time is t0)."""
        self.base, self._t0, self.info = inp, float(t0), dict(info or {})
        return inp

    def push(self, t, gyr, acc, mag, inp: Inputs | None = None) -> dict[str, Result]:
        """The results for these rows (the next ones of the log)."""
        if self.base is None:
            inp = self.start(t, gyr, acc, mag)
        elif inp is None:
            inp = inputs_like(self.base, self._t0, t, gyr, acc, mag)
        dt0 = None
        if self._t_last is not None:
            dt0 = float(inp.t[0] - self._t_last)  # in the core's precision, as the C loop's steps
        out = run(inp, self.filters, self.params, self.states, dt0)
        self._t_last = inp.t[-1]
        return out
