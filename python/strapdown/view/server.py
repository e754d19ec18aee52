"""The view's local web server: the page, its status API and its WebSocket, on one port.

Everything lives under a per-run random token, `/<token>/...` (the printed URL
`/?token=<token>` redirects there, so relative URLs keep it): a request without the
right token gets 403 and no content. The WebSocket, the only way to change anything
(mode/rate switch), also needs an Origin equal to the page's own (http://<Host>), so
another web page open in the same browser can neither read the stream nor reconfigure
the board. Bound to 127.0.0.1 unless told otherwise; the Host header must then name
the loopback (no DNS rebinding). The WebSocket library is `websockets` (PyPI).
"""
from __future__ import annotations

import asyncio
import hmac
import http
import json
import mimetypes
import secrets
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.server import broadcast, serve
from websockets.datastructures import Headers
from websockets.http11 import Response

from ..errors import InputError
from ..io import serial_protocol as sp
from .hub import Hub

STATIC = Path(__file__).parent / "static"
WASM = STATIC / "sd_core.wasm"   # the C core for the page's raw mode (make view-wasm; not in git)
LOOPBACK = {"127.0.0.1", "localhost", "::1", "[::1]"}
BATCH_S = 0.025   # samples are sent in batches, 40 per second (100 Hz: 2-3 per batch)


def _response(status: int, body: bytes, ctype: str = "text/plain; charset=utf-8", extra=()) -> Response:
    h = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))),
                 ("Cache-Control", "no-store"), ("X-Content-Type-Options", "nosniff"),
                 ("Referrer-Policy", "no-referrer"), *extra])
    return Response(status, http.HTTPStatus(status).phrase, h, body)


class ViewServer:
    def __init__(self, hub: Hub, source, host: str = "127.0.0.1", port: int = 0, token: str | None = None,
                 wasm: Path | None = WASM):
        self.hub, self.source, self.host, self.port = hub, source, host, port
        self.token = token or secrets.token_hex(24)
        self.clients: set = set()
        self.refused: list[str] = []   # why requests were refused (tests, the log)
        self._files = {p.name: p for p in STATIC.iterdir() if p.is_file() and p.name != WASM.name}
        if wasm is not None and Path(wasm).is_file():  # else 404: the page says raw mode is unavailable
            self._files[WASM.name] = Path(wasm)

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("", "0.0.0.0", "::") else self.host
        host = f"[{host}]" if ":" in host and not host.startswith("[") else host
        return f"http://{host}:{self.port}/?token={self.token}"

    # --- checks --------------------------------------------------------------------
    def _token_ok(self, tok: str | None) -> bool:
        return tok is not None and hmac.compare_digest(tok.encode(), self.token.encode())

    def _host_ok(self, host: str | None) -> bool:
        if not host:
            return False
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        return self.host not in LOOPBACK or name in LOOPBACK

    def _refuse(self, why: str) -> Response:
        self.refused.append(why)
        return _response(403, b"forbidden\n")

    def process_request(self, connection, request):
        parts = urlsplit(request.path)
        host = request.headers.get("Host")
        if not self._host_ok(host):
            return self._refuse("host")
        segs = parts.path.split("/")
        if parts.path == "/":
            tok = parse_qs(parts.query).get("token", [None])[0]
            if not self._token_ok(tok):
                return self._refuse("token")
            return _response(303, b"", extra=[("Location", f"/{self.token}/")])
        if len(segs) < 3 or not self._token_ok(segs[1]):
            return self._refuse("token")
        rest = "/".join(segs[2:])
        if rest == "ws":
            origin = request.headers.get("Origin")
            if origin != f"http://{host}":
                return self._refuse("origin")
            return None  # the WebSocket handshake goes on
        if rest in ("", "index.html"):
            return self._file("index.html")
        if rest == "api/status":
            st = dict(self.hub.status, sample_rate=self.hub.sample_rate(), counts=self.hub.counts,
                      samples=self.hub.count)
            return _response(200, json.dumps(st).encode(), "application/json")
        if rest.startswith("static/") and rest[7:] in self._files:
            return self._file(rest[7:])
        return _response(404, b"not found\n")

    def _file(self, name: str) -> Response:
        ctype = {"js": "text/javascript", "mjs": "text/javascript", "html": "text/html", "css": "text/css",
                 "wasm": "application/wasm"}.get(name.rsplit(".", 1)[-1]) \
            or mimetypes.guess_type(name)[0] or "application/octet-stream"
        if ctype.startswith("text/"):
            ctype += "; charset=utf-8"
        return _response(200, self._files[name].read_bytes(), ctype,
                         extra=[("Content-Security-Policy", "default-src 'self'; script-src 'self' 'wasm-unsafe-eval'; connect-src 'self'; "
                                 "img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'")])

    # --- WebSocket -----------------------------------------------------------------
    async def handler(self, ws) -> None:
        hello = {"type": "hello", "frame": self.hub.frame, "status": dict(self.hub.status),
                 "modes": list(sp.MODES), "configurable": self.source.kind in ("hil", "port"),
                 "history": self.hub.history()}
        await ws.send(json.dumps(hello, allow_nan=False))
        self.clients.add(ws)
        try:
            async for msg in ws:
                await self._command(ws, msg)
        finally:
            self.clients.discard(ws)

    async def _command(self, ws, msg) -> None:
        try:
            cmd = json.loads(msg)
            if not isinstance(cmd, dict) or cmd.get("type") != "config":
                raise InputError("unknown command")
            cfg = {k: cmd[k] for k in ("mode", "rate_hz") if k in cmd}
            text = await asyncio.to_thread(self.source.configure, cfg)
            reply = {"type": "reply", "ok": True, "message": text}
        except (InputError, ValueError, TypeError, KeyError) as e:
            reply = {"type": "reply", "ok": False, "message": str(e)}
        await ws.send(json.dumps(reply))

    async def _pump(self) -> None:
        while True:
            await asyncio.sleep(BATCH_S)
            rows, status = self.hub.take()
            if (rows or status) and self.clients:
                msg = {"type": "batch", "rows": rows}
                if status:
                    msg["status"] = status
                broadcast(self.clients, json.dumps(msg, allow_nan=False))

    async def run(self, ready=None, stop: asyncio.Event | None = None) -> None:
        async with serve(self.handler, self.host, self.port, process_request=self.process_request,
                         server_header=None, max_size=2**16) as server:
            self.port = server.sockets[0].getsockname()[1]
            if ready is not None:
                ready(self)
            pump = asyncio.create_task(self._pump())
            try:
                await (stop.wait() if stop is not None else asyncio.Future())
            finally:
                pump.cancel()
