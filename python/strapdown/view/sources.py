"""Where the view's samples come from: the parts the library holds (a log replayed, the
board's frames to samples); the simulated and the real board, which drive `strapdown hil`'s
harness and `strapdown record`'s recorder, are in cli/view.py.

Each source runs in its own thread, publishes to a Hub and never raises: a failure
becomes the status's one-line `error` (state "error"), a port that goes away becomes
state "disconnected" until it comes back.
"""
from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from ..attitude.reference import acc_ref
from ..errors import InputError, error_line
from ..io import serial_protocol as sp
from .hub import Hub

NAN4 = (math.nan,) * 4


class Source:
    kind = "?"

    def __init__(self, hub: Hub):
        self.hub = hub
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self._main, name=f"view-{self.kind}", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self.stop_event.set()
        self._close()
        self.thread.join(timeout)

    def configure(self, cfg: dict) -> str:
        """A mode/rate switch asked by the page; returns what was done (InputError: refused)."""
        raise InputError(f"a {self.kind} source has no board to configure")

    def _close(self) -> None:
        pass

    def _main(self) -> None:
        try:
            self.run()
        except Exception as e:  # noqa: BLE001 - shown in the page, never a dead thread
            self.hub.update(state="error", error=error_line(e))

    def run(self) -> None:
        raise NotImplementedError


class ReplaySource(Source):
    """A log any reader accepts, estimated on the host (strapdown.estimate's C core),
    sent at its own time stamps, `speed` times faster."""
    kind = "replay"

    def __init__(self, hub: Hub, path: str, speed: float = 1.0, mode: str = "mekf",
                 frame: str | None = None, loop: bool = False):
        super().__init__(hub)
        self.path, self.speed, self.mode, self.frame, self.loop = path, speed, mode, frame, loop

    def load(self):
        from .. import attitude, io
        rec = io.load(self.path)
        frame = self.frame or getattr(rec, "frame", None) or "ned"
        inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, frame=frame)
        res = attitude.run(inp, [self.mode])[self.mode]
        return np.asarray(rec.t, float), res.q, np.asarray(res.flags, int), frame

    def run(self) -> None:
        self.hub.update(state="loading", source=f"replay {Path(self.path).name}", mode=self.mode)
        try:
            t, q, flags, frame = self.load()
        except (InputError, OSError, ValueError) as e:
            self.hub.update(state="error", error=error_line(e))
            return
        self.hub.frame = frame
        rate = (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else None
        self.hub.update(state="streaming", frame=frame, rate_hz=None if rate is None else round(rate, 2),
                        speed=self.speed, duration_s=float(t[-1] - t[0]))
        while not self.stop_event.is_set():
            self._play(t, q, flags)
            if not self.loop:
                break
            self.hub.reset_rate()
        if not self.stop_event.is_set():
            self.hub.update(state="ended")

    def _play(self, t, q, flags) -> None:
        t0, k, n = time.monotonic(), 0, len(t)
        while k < n and not self.stop_event.is_set():
            now = time.monotonic()
            due = t0 + (t[k] - t[0]) / self.speed
            if now < due:
                self.stop_event.wait(min(due - now, 0.05))
                continue
            while k < n and t0 + (t[k] - t[0]) / self.speed <= now:
                self.hub.push(t[k], q[k], flags[k], time.time() - (now - t0 - (t[k] - t[0]) / self.speed))
                k += 1


class BoardStream:
    """The board's frames -> samples and status (shared by the simulated and the real board)."""

    def __init__(self, hub: Hub):
        self.hub = hub
        self.dec = sp.Decoder()
        self.conv = sp.SampleConverter()
        self._last_status = 0.0
        self._unpublished = False
        self._resets = 0

    def frames(self, data: bytes) -> list:
        out = self.dec.feed(data)
        if not out:
            self._unpublished = True  # garbage or a corrupted frame: counts changed
        return out

    def handle(self, fr, sent: float | None = None) -> None:
        r = self.conv.row(fr)
        if r is None:
            if fr.type == sp.HELLO:
                self.hub.reset_rate()
            self._publish(force=fr.type in (sp.HELLO, sp.CONFIG_ACK, sp.STATUS))
            return
        sensors = [*r["gyr"], *r["acc"], *r["mag"]] if fr.type == sp.RAW else None
        self.hub.push(r["t"], r.get("q", NAN4), r.get("flags", 0), sent, sensors)
        self.missed = r["missed"]
        self._row = r
        self._publish()

    def idle(self) -> None:
        """The link went quiet: publish what the last bytes changed (a throttled publish
        may have skipped them, and with no frame coming none would follow)."""
        if self._unpublished:
            self._publish(force=True)

    def _publish(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_status < 0.25:
            self._unpublished = True
            return
        self._unpublished = False
        self._last_status = now
        s = self.dec.stats()
        st = self.conv.status or {}
        cfg = self.conv.config or {}
        r = getattr(self, "_row", None) or {}
        kw = {"crc_errors": s["corrupted"], "dropped": s["dropped"], "garbage_bytes": s["garbage_bytes"],
              "board_resets": s["resets"], "frames": s["frames"], "missed": r.get("missed", 0)}
        if cfg:
            kw.update(mode=cfg["mode"], rate_hz=cfg["rate_hz"],
                      frame="enu" if cfg.get("frame") == 1 else "ned")
            self.hub.frame = kw["frame"]
        # the references a raw-mode page filters with: the board's configured field (its
        # default before a CONFIG_ACK), gravity's direction in its frame
        frame = kw.get("frame", self.hub.frame)
        kw["ref"] = {"acc": acc_ref(frame).tolist(),
                     "mag": [float(v) for v in (cfg or sp.default_config())["mag_ref"]]}
        if r:
            kw.update(flags=r.get("flags", 0), rest=bool(r.get("flags", 0) & 0x40),
                      mag_rejected=bool(r.get("flags", 0) & 0xA0),
                      cal=f"{r['cal_src']} {r['cal_hash']:04x}, gyro {r['gyr_cal']}")
        if st:
            kw.update(board_link_errors=st["rx_crc"] + st["rx_bad"], late=st["late"],
                      i2c_errors=st["i2c_err"], watchdog_resets=st["wdt_resets"],
                      cal_status=f"{st['cal_src']} {st['cal_hash']:04x}, gyro {st['gyr_cal']}")
        self.hub.update(**kw)
