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
import sys
from pathlib import Path

from ..errors import InputError
from ..io import serial_protocol as sp


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="live 3D view of the attitude in a browser",
                       description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--replay", metavar="LOG", help="replay a log (any format `estimate` reads)")
    src.add_argument("--hil", metavar="TRAJ.csv", help="the firmware on the simulated board, live")
    src.add_argument("--port", metavar="DEV", help="a real board's serial port, e.g. /dev/ttyACM0")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="replay: start again at the end")
    p.add_argument("--filter", default="ekf_rw", help="replay: host filter (default ekf_rw)")
    p.add_argument("--mode", choices=list(sp.MODES), default="ekf", help="hil: board mode (default ekf)")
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
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--exit-after", type=float, metavar="S", help=argparse.SUPPRESS)  # tests, bench
    p.set_defaults(func=run)


def make_source(args, hub):
    from ..view import sources
    if args.replay:
        if not args.speed > 0:
            raise InputError("--speed must be positive")
        return sources.ReplaySource(hub, args.replay, args.speed, args.filter, args.frame, args.loop)
    if args.hil:
        if args.duration is not None and not args.duration > 0:
            raise InputError("--duration must be positive")
        return sources.HilSource(hub, args.hil, args.mode, args.rate, args.frame, args.duration,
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
    return sources.PortSource(hub, args.port, args.baud, args.record, base_config=base)


def run(args) -> int:
    from ..view.hub import Hub
    from ..view.server import LOOPBACK, ViewServer
    hub = Hub(args.frame or "ned")
    source = make_source(args, hub)
    if args.host not in LOOPBACK:
        print(f"strapdown view: warning: listening on {args.host}: other machines on the network "
              f"can reach the page (the token still guards it)", file=sys.stderr)
    server = ViewServer(hub, source, args.host, args.http_port)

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
