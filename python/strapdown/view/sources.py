"""Where the view's samples come from: a log replayed, the simulated board, a real board.

Each source runs in its own thread, publishes to a Hub and never raises: a failure
becomes the status's one-line `error` (state "error"), a port that goes away becomes
state "disconnected" until it comes back.
"""
from __future__ import annotations

import argparse
import math
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import serial_protocol as sp
from .hub import Hub

NAN4 = (math.nan,) * 4


def _one_line(e: BaseException) -> str:
    msg = " | ".join(p.strip() for p in str(e).splitlines() if p.strip())
    return msg if isinstance(e, InputError) else f"{type(e).__name__}: {msg}"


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
            self.hub.update(state="error", error=_one_line(e))

    def run(self) -> None:
        raise NotImplementedError


class ReplaySource(Source):
    """A log any reader accepts, estimated on the host (strapdown.estimate's C core),
    sent at its own time stamps, `speed` times faster."""
    kind = "replay"

    def __init__(self, hub: Hub, path: str, speed: float = 1.0, mode: str = "ekf_rw",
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
            self.hub.update(state="error", error=_one_line(e))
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
        self._resets = 0

    def frames(self, data: bytes) -> list:
        return self.dec.feed(data)

    def handle(self, fr, sent: float | None = None) -> None:
        r = self.conv.row(fr)
        if r is None:
            if fr.type == sp.HELLO:
                self.hub.reset_rate()
            self._publish(force=fr.type in (sp.HELLO, sp.CONFIG_ACK, sp.STATUS))
            return
        self.hub.push(r["t"], r.get("q", NAN4), r.get("flags", 0), sent)
        self.missed = r["missed"]
        self._row = r
        self._publish()

    def _publish(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_status < 0.25:
            return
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
        if r:
            kw.update(flags=r.get("flags", 0), rest=bool(r.get("flags", 0) & 0x40),
                      mag_rejected=bool(r.get("flags", 0) & 0xA0),
                      cal=f"{r['cal_src']} {r['cal_hash']:04x}, gyro {r['gyr_cal']}")
        if st:
            kw.update(board_link_errors=st["rx_crc"] + st["rx_bad"], late=st["late"],
                      i2c_errors=st["i2c_err"], watchdog_resets=st["wdt_resets"],
                      cal_status=f"{st['cal_src']} {st['cal_hash']:04x}, gyro {st['gyr_cal']}")
        self.hub.update(**kw)


def hil_args(traj: str, mode: str, rate: int, frame: str | None, duration: float | None) -> argparse.Namespace:
    """The options `strapdown hil` takes, as its functions want them."""
    return argparse.Namespace(trajectory=traj, mode=mode, rate=rate, frame=frame, mag_ref=None,
                              triad="balanced", mag_offset=None, mag_soft=None, duration=duration,
                              absent=None, uart_dump=None)


class HilSource(Source):
    """The firmware on the simulated board (`strapdown hil`'s harness), its UART read as
    it is written and each frame released at its board time: live, at real time (the
    harness runs faster than real time on an idle machine; on a loaded one, slower, the
    frames are shown as they come and the sample rate shows it)."""
    kind = "hil"

    def __init__(self, hub: Hub, traj: str, mode: str = "ekf", rate: int = 50,
                 frame: str | None = None, duration: float | None = None, build: bool = True):
        super().__init__(hub)
        self.args = hil_args(traj, mode, rate, frame, duration)
        self.build = build
        self.proc: subprocess.Popen | None = None
        self._restart = threading.Event()
        self._lock = threading.Lock()

    def configure(self, cfg: dict) -> str:
        mode, rate = cfg.get("mode", self.args.mode), int(cfg.get("rate_hz", self.args.rate))
        if mode not in sp.MODES:
            raise InputError(f"unknown mode {mode!r}")
        sp.pack_config({"mode": mode, "rate_hz": rate})  # refuses what the board would
        with self._lock:
            self.args.mode, self.args.rate = mode, rate
        # the simulated board takes a CONFIG at start-up only, as the real one: restart it
        self._restart.set()
        self._kill()
        return f"simulated board restarted with mode {mode}, {rate} Hz"

    def _kill(self) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            p.kill()

    def _close(self) -> None:
        self._kill()

    def run(self) -> None:
        from .. import io
        from ..attitude.reference import mag_ref_from_rest
        from ..cli import hil
        self.hub.update(state="loading", source=f"hil {Path(self.args.trajectory).name}")
        try:
            hil.check_options(self.args)
            rec, _ = hil.board_samples(io.load(self.args.trajectory))
            self.args.frame = self.args.frame or getattr(rec, "frame", None) or "ned"
            mag_ref, _ = mag_ref_from_rest(rec.t, rec.acc, rec.mag)
        except (InputError, OSError, ValueError) as e:
            self.hub.update(state="error", error=_one_line(e))
            return
        with tempfile.TemporaryDirectory(prefix="strapdown-view-") as tmp:
            from ..recording import Recording, write_csv
            traj = Path(tmp) / "traj.csv"
            write_csv(Recording(rec.t, rec.gyr, rec.acc, rec.mag), traj)
            while not self.stop_event.is_set():
                self._restart.clear()
                try:
                    if self.build:
                        self.hub.update(state="building", error=None)
                        hil.build(self.args.mode)
                    self._run_once(hil, traj, Path(tmp) / "config.bin", mag_ref)
                except (InputError, OSError) as e:
                    self.hub.update(state="error", error=_one_line(e))
                    return
                if not self._restart.is_set() and not self.stop_event.is_set():
                    # the trajectory is over; a CONFIG from the page runs the board again
                    self.hub.update(state="ended")
                    while not self.stop_event.is_set() and not self._restart.wait(0.2):
                        pass

    def _run_once(self, hil, traj: Path, cfg_path: Path, mag_ref) -> None:
        with self._lock:
            args = argparse.Namespace(**vars(self.args))
        cfg_path.write_bytes(sp.config_frame(hil.board_config(args, mag_ref)))
        d = hil.fw_dir(args.mode)
        cmd = [str(d / "hil_sim"), "--firmware", str(d / "strapdown_imu.elf"), "--traj", str(traj),
               "--uart-in", str(cfg_path), "--uart-out", "/dev/stdout", "--quiet"]
        if args.duration is not None:
            cmd += ["--duration", str(args.duration)]
        stream = BoardStream(self.hub)
        self.hub.reset_rate()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
        self.hub.update(state="streaming", mode=args.mode, rate_hz=args.rate, error=None)
        wall0, t_first = None, None
        try:
            while not self.stop_event.is_set():
                chunk = self.proc.stdout.read1(4096) if hasattr(self.proc.stdout, "read1") \
                    else self.proc.stdout.read(4096)
                if not chunk:
                    break
                for fr in stream.frames(chunk):
                    t = fr.t_us * 1e-6
                    if wall0 is None:
                        wall0, t_first = time.monotonic(), t
                    due = wall0 + (t - t_first)
                    while not self.stop_event.is_set() and time.monotonic() < due:
                        self.stop_event.wait(min(due - time.monotonic(), 0.05))
                    # it leaves the board now: at its board time, or as it comes when the
                    # simulator runs slower than real time (a loaded machine)
                    stream.handle(fr, time.time())
                    if self.stop_event.is_set() or self._restart.is_set():
                        return
        finally:
            self._kill()
            err = self.proc.stderr.read().decode(errors="replace").strip() if self.proc.stderr else ""
            rc = self.proc.wait()
            self.proc.stdout.close()
            self.proc.stderr.close()
            stream._publish(force=True)
        if rc != 0 and not self._restart.is_set() and not self.stop_event.is_set():
            raise InputError("simulator failed: " + (err.splitlines() or [f"exit {rc}"])[-1])


class PortSource(Source):
    """A real board on a serial port (what `strapdown record` speaks); the port is
    reopened when it comes back after a disconnection; optionally recorded to CSV."""
    kind = "port"

    def __init__(self, hub: Hub, port: str, baud: int = 115200, record: str | None = None,
                 retry_s: float = 0.5, base_config: dict | None = None):
        super().__init__(hub)
        self.port, self.baud, self.record, self.retry_s = port, baud, record, retry_s
        self.base_config = dict(base_config or {})
        self._cfg_frame = sp.config_frame(self.base_config) if self.base_config else None
        self._ser = None
        self.recorder = None

    def configure(self, cfg: dict) -> str:
        conf = dict(self.base_config, **{k: cfg[k] for k in ("mode", "rate_hz") if k in cfg})
        frame = sp.config_frame(conf)  # refuses what the board would
        self.base_config, self._cfg_frame = conf, frame
        ser = self._ser
        if ser is None:
            return "configuration kept: sent when the board is back"
        # the board takes a CONFIG at start-up only: reset it (DTR, as opening the port
        # does on an Uno) and send it after its HELLO
        try:
            ser.dtr = False
            time.sleep(0.05)
            ser.dtr = True
        except Exception as e:  # noqa: BLE001 - a pty or an adapter without DTR
            return f"configuration kept, but the board could not be reset ({_one_line(e)}): reset it"
        return f"board reset, mode {conf.get('mode')} at {conf.get('rate_hz')} Hz sent after its HELLO"

    def _close(self) -> None:
        ser = self._ser
        if ser is not None:
            try:
                ser.cancel_read()
            except Exception:  # noqa: BLE001
                pass

    def run(self) -> None:
        import serial
        from ..cli.record import Recorder
        self.hub.update(state="connecting", source=f"port {self.port}")
        fh = None
        if self.record:
            fh = open(self.record, "w", newline="")
            self.recorder = Recorder(fh, progress=False, path=self.record)
        stream = BoardStream(self.hub)
        try:
            while not self.stop_event.is_set():
                try:
                    ser = serial.Serial(self.port, self.baud, timeout=0.1)
                except (serial.SerialException, OSError, ValueError) as e:
                    self.hub.update(state="disconnected", error=f"{self.port}: {_one_line(e)}")
                    self.stop_event.wait(self.retry_s)
                    continue
                self._ser = ser
                self.hub.update(state="streaming", error=None)
                try:
                    self._read(ser, stream)
                except (serial.SerialException, OSError) as e:
                    self.hub.update(state="disconnected", error=f"{self.port}: {_one_line(e)}")
                finally:
                    self._ser = None
                    try:
                        ser.close()
                    except Exception:  # noqa: BLE001
                        pass
                stream._publish(force=True)
        finally:
            if self.recorder is not None:
                self.recorder.finish()
                fh.close()

    def _read(self, ser, stream: BoardStream) -> None:
        while not self.stop_event.is_set():
            chunk = ser.read(max(1, ser.in_waiting or 1))
            if not chunk:
                if not Path(self.port).exists():  # a USB adapter unplugged: no error from read
                    raise OSError(f"{self.port} went away")
                continue
            now = time.time()
            if self.recorder is not None:
                self.recorder.feed(chunk)
            for fr in stream.frames(chunk):
                if fr.type == sp.HELLO and self._cfg_frame is not None:
                    ser.write(self._cfg_frame)
                stream.handle(fr, now)
