"""strapdown view without a browser: the server's refusals, errors and sources."""
from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys

import pytest
from view_helpers import get, status, turning_log, view_server, wait_for
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from strapdown.io import serial_protocol as sp


def ws_try(base, token, origin):
    """('open', first message type) or ('refused', HTTP status) of a WebSocket handshake."""
    async def go():
        try:
            async with connect(f"ws://{base[7:]}/{token}/ws", origin=origin, open_timeout=10) as ws:
                return "open", json.loads(await asyncio.wait_for(ws.recv(), 10))["type"]
        except InvalidStatus as e:
            return "refused", e.response.status_code
    return asyncio.run(go())


def test_token_and_origin_are_required(tmp_path):
    log = tmp_path / "log.csv"
    turning_log(log, seconds=2.0)
    with view_server("--replay", log) as (base, token, _):
        own = base
        # the page: no token, a wrong one, the right one
        assert get(f"{base}/")[0] == 403
        assert get(f"{base}/?token={'0' * len(token)}")[0] == 403
        assert get(f"{base}/{'0' * len(token)}/")[0] == 403
        assert get(f"{base}/{'0' * len(token)}/api/status")[0] == 403
        assert get(f"{base}/{'0' * len(token)}/static/view.js")[0] == 403
        code, body = get(f"{base}/{token}/")
        assert code == 200 and b"Strapdown view" in body
        assert get(f"{base}/{token}/static/three.module.js")[0] == 200
        # a name that is not the loopback's (DNS rebinding) is refused even with the token
        assert get(f"{base}/{token}/", {"Host": "attacker.example:80"})[0] == 403
        # the WebSocket: a foreign page's Origin and a wrong token are refused (a server
        # without the Origin check fails the first assertion: tried)
        assert ws_try(base, token, "http://evil.example") == ("refused", 403)
        assert ws_try(base, token, None) == ("refused", 403)
        assert ws_try(base, "0" * len(token), own) == ("refused", 403)
        assert ws_try(base, token, own) == ("open", "hello")


def test_a_refused_log_shows_the_readers_error(tmp_path):
    from strapdown import io
    from strapdown.errors import InputError
    bad = tmp_path / "bad.csv"
    bad.write_text("t,gyr_x,gyr_y\n0,1,2\n1,2,3\n")
    with pytest.raises(InputError) as e:
        io.load(str(bad))
    with view_server("--replay", bad) as (base, token, _):
        st = wait_for(lambda: (s := status(base, token))["state"] == "error" and s, 30, "error state")
    assert st["error"] == str(e.value) and "\n" not in st["error"]


def test_wrong_options_are_one_line_errors(tmp_path):
    r = subprocess.run([sys.executable, "-m", "strapdown.cli.main", "view", "--replay", "x.csv",
                        "--speed", "0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip() == "strapdown view: error: --speed must be positive"


def test_other_host_warns(tmp_path):
    log = tmp_path / "log.csv"
    turning_log(log, seconds=1.0)
    r = subprocess.run([sys.executable, "-m", "strapdown.cli.main", "view", "--replay", str(log),
                        "--host", "0.0.0.0", "--http-port", "0", "--exit-after", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "warning: listening on 0.0.0.0" in r.stderr


def test_replay_streams_every_sample_at_its_pace(tmp_path):
    log = tmp_path / "log.csv"
    t = turning_log(log, seconds=2.0, rate=100.0)
    with view_server("--replay", log, "--speed", "4") as (base, token, _):
        st = wait_for(lambda: (s := status(base, token))["state"] == "ended" and s, 30, "end of replay")
    assert st["samples"] == len(t)
    assert st["rate_hz"] == pytest.approx(100.0)


def write_all(fd, data: bytes) -> None:
    """All of data into a pty: a write to the master may take only part of a large buffer."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def pty_board(link):
    """A pty standing for the board's USB serial port at the path `link`."""
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    if os.path.lexists(link):
        os.unlink(link)
    os.symlink(os.ttyname(slave), link)
    return master, slave


@pytest.mark.hil
def test_board_port_that_disappears_shows_disconnected_and_resumes(tmp_path, hil_uart):
    link = str(tmp_path / "ttyBOARD")
    master, slave = pty_board(link)
    with view_server("--port", link) as (base, token, _):
        # pyserial flushes what came before it opened the port: write once it has
        wait_for(lambda: status(base, token)["state"] == "streaming", 30, "port open")
        write_all(master, hil_uart[: len(hil_uart) // 2])
        wait_for(lambda: status(base, token)["samples"] > 10, 30, "samples")
        os.close(master)
        os.close(slave)
        os.unlink(link)  # unplugged: the device node goes
        wait_for(lambda: status(base, token)["state"] == "disconnected", 30, "disconnected")
        n0 = status(base, token)["samples"]
        master, slave = pty_board(link)  # plugged in again
        wait_for(lambda: status(base, token)["state"] == "streaming", 30, "streaming again")
        write_all(master, hil_uart[len(hil_uart) // 2:])
        wait_for(lambda: status(base, token)["samples"] > n0 + 10, 30, "samples after the return")
    os.close(master)
    os.close(slave)


@pytest.mark.hil
def test_board_port_records_on_request(tmp_path, hil_uart):
    link = str(tmp_path / "ttyBOARD")
    master, slave = pty_board(link)
    out = tmp_path / "rec.csv"
    dec, conv = sp.Decoder(), sp.SampleConverter()
    n_rows = sum(conv.row(f) is not None for f in dec.feed(hil_uart))
    with view_server("--port", link, "--record", out) as (base, token, _):
        wait_for(lambda: status(base, token)["state"] == "streaming", 30, "port open")
        write_all(master, hil_uart)
        wait_for(lambda: status(base, token)["samples"] == n_rows, 30, "all samples")
    os.close(master)
    os.close(slave)
    lines = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")]  # header lines
    assert lines[0].startswith("t,gyr_x") and len(lines) == n_rows + 1


@pytest.fixture(scope="module")
def hil_uart(tmp_path_factory, built):  # the simulated board: its tests are hil
    from view_helpers import hil_capture
    return hil_capture(tmp_path_factory.mktemp("hil"))[1]


def test_counts_of_the_last_bytes_are_published_when_the_link_goes_quiet(hil_uart):
    """The status is published at most every 0.25 s; corrupted bytes right after a publish,
    with nothing after them, reach the page once the link is quiet (BoardStream.idle, the
    port reader's empty read). Without idle() the page kept the older counts (the flaky
    browser test's 8 instead of 11 CRC errors under load)."""
    from strapdown.view.hub import Hub
    from strapdown.view.sources import BoardStream
    hub = Hub()
    stream = BoardStream(hub)
    from strapdown.io import serial_protocol as sp
    k = hil_uart.find(sp.SYNC, len(hil_uart) // 2)  # a frame start mid-capture
    k2 = hil_uart.find(sp.SYNC, k + 2)
    for fr in stream.frames(hil_uart[:k]):
        stream.handle(fr)
    bad = bytearray(hil_uart[k:k2])
    bad[-3] ^= 0x41  # that frame corrupted, and nothing after it
    import time
    stream._last_status = time.monotonic()  # a publish just happened: the tail is throttled
    for fr in stream.frames(bytes(bad)):
        stream.handle(fr)
    want = stream.dec.stats()["corrupted"]
    assert want >= 1 and hub.status.get("crc_errors") != want
    stream.idle()
    assert hub.status["crc_errors"] == want
