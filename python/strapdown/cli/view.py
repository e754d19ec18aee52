"""strapdown view: watch the attitude live in a browser (local web app, no internet needed).

Sources: a real board (--port, what `record` speaks, recorded with --record), the
simulated board at real time (--hil TRAJ.csv, what `hil` runs) or any log the readers
accept (--replay LOG.csv, estimated on the host). Prints the page's URL, with its
per-run token; serves until Ctrl-C (or --exit-after).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ..errors import InputError
from ..io import serial_protocol as sp
from ..view.hub import Hub
from ..errors import error_line
from ..view.sources import BoardStream, ReplaySource, Source
from ..board import compare as board_cmp
from ..board import firmware as board_fw


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="live 3D view of the attitude in a browser",
                       description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--replay", metavar="LOG", help="replay a log (any format `estimate` reads)")
    src.add_argument("--hil", metavar="TRAJ.csv", help="the firmware on the simulated board, live")
    src.add_argument("--port", metavar="DEV", help="a real board's serial port, e.g. /dev/ttyACM0")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="replay: start again at the end")
    p.add_argument("--filter", default="mekf", help="replay: host filter (default mekf, as estimate)")
    p.add_argument("--mode", choices=list(sp.MODES), default="mekf",
                   help="hil: board mode (default mekf, the board's own)")
    p.add_argument("--rate", type=int, default=50, help="hil: board sample rate, Hz (default 50)")
    p.add_argument("--frame", choices=["ned", "enu"], default=None,
                   help="navigation frame (default: the log's, else NED)")
    p.add_argument("--duration", type=float, help="hil: simulated seconds (default: the trajectory's)")
    p.add_argument("--no-build", action="store_true", help="hil: do not run make first")
    p.add_argument("--baud", type=int, default=115200, help="port: baud rate (default 115200)")
    p.add_argument("--record", metavar="CSV", help="port: record the stream to this CSV (as `record`)")
    p.add_argument("--config", metavar="JSON", help="port: configuration sent after the board's HELLO "
                   "(as `record --config`); the page's mode/rate switch changes its mode and rate")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this "
                   "machine only)")
    p.add_argument("--http-port", type=int, default=8765, help="TCP port (default 8765; 0: any free one)")
    p.add_argument("--wasm", metavar="PATH", help="the C core in WebAssembly that the page runs on a "
                   "board in raw mode (default: the package's, made by `make view-wasm`; 'none': "
                   "serve none)")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--exit-after", type=float, metavar="S", help=argparse.SUPPRESS)  # tests, bench
    p.set_defaults(func=run)


def make_source(args, hub):
    if args.replay:
        if not args.speed > 0:
            raise InputError("--speed must be positive")
        return ReplaySource(hub, args.replay, args.speed, args.filter, args.frame, args.loop)
    if args.hil:
        if args.duration is not None and not args.duration > 0:
            raise InputError("--duration must be positive")
        return HilSource(hub, args.hil, args.mode, args.rate, args.frame, args.duration,
                                 build=not args.no_build)
    base = {}
    if args.config:
        try:
            base = json.loads(Path(args.config).read_text())
            if not isinstance(base, dict):
                raise ValueError("not a JSON object")
            sp.config_frame(base)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise InputError(f"{args.config}: not a usable configuration ({e})")
    if args.record:
        try:
            open(args.record, "a").close()
        except OSError as e:
            raise InputError(f"cannot write {args.record}: {e.strerror}")
    return PortSource(hub, args.port, args.baud, args.record, base_config=base)


def run(args) -> int:
    from ..view.server import LOOPBACK, ViewServer
    hub = Hub(args.frame or "ned")
    source = make_source(args, hub)
    if args.host not in LOOPBACK:
        print(f"strapdown view: warning: listening on {args.host}: other machines on the network "
              f"can reach the page (the token still guards it)", file=sys.stderr)
    from ..view.server import WASM
    wasm = None if args.wasm == "none" else Path(args.wasm) if args.wasm else WASM
    if wasm is not None and not wasm.is_file():
        print(f"strapdown view: {wasm}: no such file; the page's raw-mode estimation is unavailable "
              f"(make view-wasm)", file=sys.stderr)
    server = ViewServer(hub, source, args.host, args.http_port, wasm=wasm)

    def ready(srv):
        print(f"strapdown view: {srv.url}", flush=True)
        if args.open:
            import webbrowser
            webbrowser.open(srv.url)

    async def main():
        stop = asyncio.Event()
        import signal
        # SIGTERM stops as Ctrl-C does: the source closes, a recording is completed
        asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
        if args.exit_after:
            asyncio.get_running_loop().call_later(args.exit_after, stop.set)
        await server.run(ready, stop)

    source.start()
    try:
        asyncio.run(main())
    except OSError as e:
        raise InputError(f"cannot listen on {args.host}:{args.http_port}: {e.strerror or e}")
    finally:
        source.stop()
    return 0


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

    def __init__(self, hub: Hub, traj: str, mode: str = "mekf", rate: int = 50,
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
        from . import hil
        self.hub.update(state="loading", source=f"hil {Path(self.args.trajectory).name}")
        try:
            hil.check_options(self.args)
            rec, _ = board_cmp.board_samples(io.load(self.args.trajectory))
            self.args.frame = self.args.frame or getattr(rec, "frame", None) or "ned"
            mag_ref, _ = mag_ref_from_rest(rec.t, rec.acc, rec.mag)
        except (InputError, OSError, ValueError) as e:
            self.hub.update(state="error", error=error_line(e))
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
                        board_fw.build(self.args.mode)
                    self._run_once(hil, traj, Path(tmp) / "config.bin", mag_ref)
                except (InputError, OSError) as e:
                    self.hub.update(state="error", error=error_line(e))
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
        cmd = board_fw.harness_cmd(args.mode, traj, cfg_path, "/dev/stdout", "--quiet")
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
            return f"configuration kept, but the board could not be reset ({error_line(e)}): reset it"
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
        from .record import Recorder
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
                    self.hub.update(state="disconnected", error=f"{self.port}: {error_line(e)}")
                    self.stop_event.wait(self.retry_s)
                    continue
                self._ser = ser
                self.hub.update(state="streaming", error=None)
                try:
                    self._read(ser, stream)
                except (serial.SerialException, OSError) as e:
                    self.hub.update(state="disconnected", error=f"{self.port}: {error_line(e)}")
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
                stream.idle()
                continue
            now = time.time()
            if self.recorder is not None:
                self.recorder.feed(chunk)
            for fr in stream.frames(chunk):
                if fr.type == sp.HELLO and self._cfg_frame is not None:
                    ser.write(self._cfg_frame)
                stream.handle(fr, now)
