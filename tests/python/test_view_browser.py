"""The view page in a real headless Chromium (Debian's chromium + chromium-driver, driven
by selenium with the system chromedriver: nothing downloaded). Marked `browser`."""
from __future__ import annotations

import base64
import io
import os
import shutil
from contextlib import contextmanager

import numpy as np
import pytest
from view_helpers import hil_capture, host_angles, status, turning_log, view_server, wait_for

from strapdown.attitude import core
from strapdown.io import serial_protocol as sp

pytestmark = pytest.mark.browser

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


@pytest.fixture(scope="module")
def browser():
    if not (os.access(CHROMIUM, os.X_OK) and shutil.which(CHROMEDRIVER)):
        pytest.fail("chromium / chromium-driver not installed (make sysdeps: apt-get install "
                    "chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    o = webdriver.ChromeOptions()
    o.binary_location = CHROMIUM
    # software WebGL (no GPU); without GPU compositing the frames are not held back by
    # a slow swap on a loaded machine
    for a in ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--disable-gpu-compositing", "--window-size=1100,900", "--enable-precise-memory-info"):
        o.add_argument(a)
    d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=o)
    d.set_script_timeout(60)
    yield d
    d.quit()


def shown(d):
    return d.execute_script("return window.sdView && window.sdView.shown")


def displayed(d):
    """(sample index, [roll, pitch, yaw] as the page prints them), read in one go."""
    idx, txt = d.execute_script(
        "return [document.getElementById('roll').dataset.index, "
        "['roll','pitch','yaw'].map(k => document.getElementById(k).textContent)]")
    return int(idx), [float(v.rstrip("°")) for v in txt]


def text(d, el_id):
    return d.execute_script(f"return document.getElementById('{el_id}').textContent")


def scene_pixels(d):
    """The 3D canvas as an (H, W, 3) array (the last frame drawn)."""
    from PIL import Image
    url = d.execute_script("return document.getElementById('scene').toDataURL('image/png')")
    img = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGB")
    return np.asarray(img, np.int16)


def differ(a, b):
    """Fraction of pixels that differ by more than 24 levels in any channel."""
    return float(np.mean(np.max(np.abs(a - b), axis=2) > 24))


def quat_angle_deg(a, b):
    """The angle of the rotation between unit quaternions a and b (rows), in float64 by
    atan2 (arccos of their dot product cannot resolve 1e-4 deg in float32)."""
    from scipy.spatial.transform import Rotation
    ra = Rotation.from_quat(np.asarray(a, float)[:, [1, 2, 3, 0]])
    rb = Rotation.from_quat(np.asarray(b, float)[:, [1, 2, 3, 0]])
    return np.degrees((ra.inv() * rb).magnitude())


def angle_err(a, b):
    d = (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0
    return np.abs(d)


def test_replay_angles_match_the_stream_and_the_model_follows(browser, tmp_path):
    d = browser
    log = tmp_path / "turn.csv"
    turning_log(log, seconds=60.0, rate=100.0)  # still turning however slow the machine
    q_host, eul_host = host_angles(log)
    with view_server("--replay", log) as (base, token, _):
        d.get(f"{base}/?token={token}")
        # the displayed angles are those of the sample they say they show (index k+1 is
        # the log's row k), within 0.1 deg, at several moments of the turn
        seen = set()
        for _ in range(6):
            wait_for(lambda: (s := shown(d)) and s["index"] not in seen and s["index"] > 20, 30,
                     "a new sample on screen")
            k, ang = displayed(d)
            seen.add(k)
            assert np.all(angle_err(ang, eul_host[k - 1]) <= 0.1), (k, ang, eul_host[k - 1])
        assert text(d, "state") == "streaming"
        assert text(d, "frame-label") == "navigation frame NED"
        # the model: two moments of the turn look different ...
        d.find_element("id", "pause").click()
        wait_for(lambda: d.execute_script("return window.sdView.paused"), 10, "pause")
        a, sa = scene_pixels(d), shown(d)
        d.find_element("id", "pause").click()
        wait_for(lambda: shown(d)["index"] > sa["index"] + 60, 30, "the board turning on")
        d.find_element("id", "pause").click()
        b, sb = scene_pixels(d), shown(d)
        turn = np.degrees(2 * np.arccos(min(1.0, abs(np.dot(sa["q"], sb["q"])))))
        assert turn > 20.0
        assert differ(a, b) > 0.01
        # ... and each matches a reference render of its pose (the page with ?pose=)
        for img, s in ((a, sa), (b, sb)):
            d.get(f"{base}/{token}/?pose={','.join(map(str, s['q']))}")
            wait_for(lambda: d.execute_script("return window.sdView.frames > 3"), 30, "reference render")
            ref = scene_pixels(d)
            assert differ(img, ref) < 0.002, differ(img, ref)
        # a wrong pose is not a match: a's image against the reference of b's pose
        assert differ(a, ref) > 0.01


@pytest.mark.hil
def test_hil_board_live_angles_match_its_stream(browser, tmp_path):
    d = browser
    traj, uart = hil_capture(tmp_path, seconds=6.0, rate=50)
    # what the board sent, decoded by the project's decoder: index k+1 = data row k
    dec, conv = sp.Decoder(), sp.SampleConverter()
    rows = [r for r in (conv.row(f) for f in dec.feed(uart)) if r is not None]
    q = np.array([r["q"] for r in rows], float)
    eul = np.degrees(core.core("float64").quat_to_euler(np.ascontiguousarray(q)))
    with view_server("--hil", traj, "--mode", "ekf", "--rate", "50", "--no-build") as (base, token, _):
        d.get(f"{base}/?token={token}")
        wait_for(lambda: text(d, "state") == "streaming", 60, "the simulated board streaming")
        seen = set()
        for _ in range(5):
            wait_for(lambda: (s := shown(d)) and s["index"] not in seen and s["q"][0] is not None, 60,
                     "a new estimate on screen")
            k, ang = displayed(d)
            seen.add(k)
            assert np.all(angle_err(ang, eul[k - 1]) <= 0.1), (k, ang, eul[k - 1])
        wait_for(lambda: text(d, "st-sample-rate") not in ("–", ""), 30, "sample rate")
        assert abs(float(text(d, "st-sample-rate").split()[0]) - 50.0) < 2.0
        assert text(d, "st-mode") == "ekf" and text(d, "st-rate") == "50 Hz"
        assert text(d, "st-cal") != "–"
        assert text(d, "st-crc") == "0"
        # the mode/rate switch: a CONFIG to the board (restarted, as the real one resets)
        from selenium.webdriver.support.ui import Select
        Select(d.find_element("id", "cfg-mode")).select_by_value("ekf_rw")
        rate = d.find_element("id", "cfg-rate")
        rate.clear()
        rate.send_keys("100")
        d.find_element("id", "cfg-send").click()
        wait_for(lambda: text(d, "st-rate") == "100 Hz" and text(d, "st-mode") == "ekf_rw", 90,
                 "the board at 100 Hz in ekf_rw")
        wait_for(lambda: text(d, "st-sample-rate") not in ("–", "") and
                 abs(float(text(d, "st-sample-rate").split()[0]) - 100.0) < 3.0, 60, "100 Hz samples")
        assert status(base, token)["mode"] == "ekf_rw"
        # a rate the board's timer cannot make is refused, with the reason
        rate.clear()
        rate.send_keys("3")
        d.find_element("id", "cfg-send").click()
        wait_for(lambda: "refused" in text(d, "cfg-reply"), 30, "the refusal")
        assert "timer cannot make" in text(d, "cfg-reply")


@pytest.mark.hil
def test_corrupted_board_link_shows_its_error_count(browser, tmp_path):
    from test_view import pty_board, write_all
    d = browser
    _, uart = hil_capture(tmp_path, seconds=4.0, rate=50)
    bad = bytearray(uart)
    rng = np.random.default_rng(1)
    for pos in rng.choice(np.arange(200, len(bad) - 200), 12, replace=False):
        bad[pos] ^= 0x41  # a flipped bit pair inside 12 frames
    bad = bytes(bad)
    expect = sp.Decoder()
    expect.feed(bad)
    assert expect.crc_errors > 0
    link = str(tmp_path / "ttyBOARD")
    master, slave = pty_board(link)
    try:
        with view_server("--port", link) as (base, token, _):
            d.get(f"{base}/?token={token}")
            wait_for(lambda: text(d, "state") == "streaming", 30, "port open")
            write_all(master, bad)
            want = (str(expect.crc_errors), str(expect.dropped))
            wait_for(lambda: (text(d, "st-crc"), text(d, "st-dropped")) == want, 30,
                     lambda: f"the error counts {want} (page: {text(d, 'st-crc')}, "
                             f"{text(d, 'st-dropped')})")
            assert int(text(d, "st-garbage")) == expect.garbage_bytes
            # unplugged: "disconnected" in the page
            os.close(master)
            os.close(slave)
            master = slave = None
            os.unlink(link)
            wait_for(lambda: text(d, "state") == "disconnected", 30, "disconnected")
    finally:
        for fd in (master, slave):
            if fd is not None:
                os.close(fd)


@pytest.mark.hil
def test_web_serial_path_decodes_board_bytes_in_the_page(browser, tmp_path):
    """The page's own link (what it does with the bytes of a port opened by Web Serial;
    the port picker itself needs a person): the bytes of a corrupted capture fed in
    chunks, the counts and the angles as the project's decoder and core give them."""
    d = browser
    _, uart = hil_capture(tmp_path, seconds=3.0, rate=50)
    bad = bytearray(uart)
    for pos in range(300, len(bad) - 300, 997):
        bad[pos] ^= 0x10
    bad = bytes(bad)
    dec, conv = sp.Decoder(), sp.SampleConverter()
    rows = [r for r in (conv.row(f) for f in dec.feed(bad)) if r is not None]
    assert dec.crc_errors > 0
    eul = np.degrees(core.core("float64").quat_to_euler(np.ascontiguousarray([r["q"] for r in rows])))
    log = tmp_path / "log.csv"
    turning_log(log, seconds=1.0)
    with view_server("--replay", log) as (base, token, _):
        d.get(f"{base}/?token={token}")
        wait_for(lambda: d.execute_script("return window.sdSerial !== undefined"), 30, "page loaded")
        for k in range(0, len(bad), 500):
            d.execute_script("window.sdSerial.feed(arguments[0])",
                             base64.b64encode(bad[k:k + 500]).decode())
        wait_for(lambda: (s := shown(d)) and s["index"] == len(rows), 30, "the last sample on screen")
        k, ang = displayed(d)
        assert np.all(angle_err(ang, eul[k - 1]) <= 0.1), (ang, eul[k - 1])
        assert text(d, "st-crc") == str(dec.crc_errors)
        assert text(d, "st-dropped") == str(dec.dropped)
        assert text(d, "st-mode") == "ekf" and text(d, "st-rate") == "50 Hz"
        assert text(d, "source").startswith("Web Serial")


def test_a_refused_log_shows_its_error_in_the_page(browser, tmp_path):
    from strapdown import io as sio
    from strapdown.errors import InputError
    bad = tmp_path / "bad.csv"
    bad.write_text("time,a,b\n0,1,2\n")
    with pytest.raises(InputError) as e:
        sio.load(str(bad))
    with view_server("--replay", bad) as (base, token, _):
        browser.get(f"{base}/?token={token}")
        wait_for(lambda: text(browser, "state") == "error", 30, "the error state")
        assert text(browser, "error") == str(e.value)
        assert browser.execute_script("return document.getElementById('error').hidden") is False


@pytest.fixture(scope="module")
def raw_capture(tmp_path_factory):
    """The simulated board in raw mode (no estimate on board): its UART bytes and the
    rows the project's decoder makes of them."""
    _, uart = hil_capture(tmp_path_factory.mktemp("raw"), seconds=5.0, rate=50, mode="raw")
    dec, conv = sp.Decoder(), sp.SampleConverter()
    rows = [r for r in (conv.row(f) for f in dec.feed(uart)) if r is not None]
    assert rows and not any("q" in r for r in rows)
    return uart, rows, conv


@contextmanager
def page_on_raw_board(d, tmp_path, uart, *server_args, query=""):
    """A pty board that sends `uart`, `strapdown view --port` on it, the page open; yields."""
    from test_view import pty_board, write_all
    link = str(tmp_path / "ttyRAW")
    master, slave = pty_board(link)
    try:
        with view_server("--port", link, *server_args) as (base, token, _):
            d.get(f"{base}/{token}/{query}")
            wait_for(lambda: text(d, "state") == "streaming", 30, "port open")
            write_all(master, uart)
            yield base, token
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.hil
@pytest.mark.parametrize("filt", ["mekf", "ekf_rw"])
def test_raw_board_is_estimated_in_the_page_by_the_wasm_core(browser, tmp_path, raw_capture, filt):
    """Raw mode over the server's WebSocket: the page steps the C core (WebAssembly) on the
    forwarded sensors; every estimate agrees with the host's float32 core on the same decoded
    samples within 1e-4 deg, flags identical. (The loader stepping ekf when ekf_rw is asked
    fails here by 5.5 deg: tried.)"""
    from strapdown import attitude
    d = browser
    uart, rows, conv = raw_capture
    t = np.array([r["t"] for r in rows])
    gyr, acc, mag = (np.array([r[k] for r in rows]) for k in ("gyr", "acc", "mag"))
    mag_ref = (conv.config or sp.default_config())["mag_ref"]
    inp, _ = attitude.prepare(gyr, acc, mag, t=t, frame="ned", mag_ref=mag_ref, precision="float32")
    host = attitude.run(inp, [filt])[filt]
    qh = np.asarray(host.q, float)
    eh = np.degrees(core.core("float64").quat_to_euler(np.ascontiguousarray(qh)))
    query = "" if filt == "mekf" else f"?filter={filt}"   # mekf: the page's default
    with page_on_raw_board(d, tmp_path, uart, query=query):
        wait_for(lambda: d.execute_script("return window.sdView.estimates().length") == len(rows), 60,
                 "every raw sample estimated in the page")
        est = d.execute_script("return window.sdView.estimates()")
        assert text(d, "st-estimate") == f"in the page: {filt} (C core, WebAssembly)"
        assert text(d, "st-mode") == "raw"
        k, ang = displayed(d)   # what is on screen is the page's estimate of that sample
    e = np.array([[np.nan if v is None else v for v in row] for row in est], float)
    assert np.array_equal(e[:, 0], np.arange(1, len(rows) + 1))
    qw = e[:, 1:5]
    ok = np.all(np.isfinite(qh), axis=1)
    assert ok.sum() > 0.9 * len(qh)
    assert np.array_equal(ok, np.all(np.isfinite(qw), axis=1))
    assert np.array_equal(e[:, 5].astype(int), np.asarray(host.flags, int))
    assert quat_angle_deg(qw[ok], qh[ok]).max() <= 1e-4, quat_angle_deg(qw[ok], qh[ok]).max()
    assert angle_err(e[ok, 6:9], eh[ok]).max() <= 1e-4, angle_err(e[ok, 6:9], eh[ok]).max()
    assert np.all(angle_err(ang, eh[k - 1]) <= 0.01), (ang, eh[k - 1])   # printed with 2 decimals


@pytest.mark.hil
def test_raw_board_without_the_wasm_core_says_so_in_one_line(browser, tmp_path, raw_capture):
    d = browser
    uart, rows, _ = raw_capture
    with page_on_raw_board(d, tmp_path, uart, "--wasm", "none"):
        wait_for(lambda: text(d, "st-received") == str(len(rows)), 60, "the raw samples counted")
        note = text(d, "wasm-note")
        assert d.execute_script("return document.getElementById('wasm-note').hidden") is False
        assert note.startswith("raw-mode estimation is unavailable") and "\n" not in note, note
        assert text(d, "st-estimate") == "none (raw)"
        assert text(d, "state") == "streaming"
        assert d.execute_script("return window.sdView.estimates().length") == 0


@pytest.fixture(scope="module")
def raw_calibrated_capture(tmp_path_factory):
    """The simulated board in raw mode with a hard-iron magnetometer and the calibration
    for it sent to the board (CALIB: offset and a soft-iron matrix): its frames name that
    calibration by its hash, announced by a CALIB_ACK and the STATUS chunks."""
    extra = ["--board-mag-hard", 8, -5, 3, "--mag-offset", 8, -5, 3,
             "--mag-soft", 1.05, 0.02, 0, 0.02, 0.95, 0, 0, 0, 1.0]
    _, uart = hil_capture(tmp_path_factory.mktemp("rawcal"), seconds=5.0, rate=50, mode="raw", extra=extra)
    dec, conv = sp.Decoder(), sp.SampleConverter()
    rows = [r for r in (conv.row(f) for f in dec.feed(uart)) if r is not None]
    assert rows and not any("q" in r for r in rows)
    assert all(r["cal_known"] for r in rows) and rows[0]["cal_hash"] != sp.calib_hash(sp.default_calib())
    return uart, rows, conv


@pytest.mark.hil
def test_raw_board_over_web_serial_is_estimated_in_the_page(browser, tmp_path, raw_calibrated_capture):
    """Raw mode over the page's own link (the bytes of a port opened by Web Serial, fed in
    chunks): the page converts the counts to SI itself (sd_protocol.mjs's SampleConverter) as
    the Python converter does, to float32 precision, and its WASM mekf's estimates agree with
    the host's float32 core on Python's samples within 1e-4 deg, flags identical. (A page that
    leaves out the magnetometer's calibration matrix fails here: tried.)"""
    from strapdown import attitude
    d = browser
    uart, rows, conv = raw_calibrated_capture
    t = np.array([r["t"] for r in rows])
    gyr, acc, mag = (np.array([r[k] for r in rows]) for k in ("gyr", "acc", "mag"))
    mag_ref = (conv.config or sp.default_config())["mag_ref"]
    inp, _ = attitude.prepare(gyr, acc, mag, t=t, frame="ned", mag_ref=mag_ref, precision="float32")
    host = attitude.run(inp, ["mekf"])["mekf"]
    qh = np.asarray(host.q, float)
    eh = np.degrees(core.core("float64").quat_to_euler(np.ascontiguousarray(qh)))
    log = tmp_path / "log.csv"
    turning_log(log, seconds=1.0)
    with view_server("--replay", log) as (base, token, _):
        d.get(f"{base}/?token={token}")
        wait_for(lambda: d.execute_script("return window.sdSerial !== undefined"), 30, "page loaded")
        for k in range(0, len(uart), 700):
            d.execute_script("window.sdSerial.feed(arguments[0])", base64.b64encode(uart[k:k + 700]).decode())
        wait_for(lambda: d.execute_script("return window.sdView.estimates().length") == len(rows), 60,
                 "every raw sample estimated in the page")
        est = d.execute_script("return window.sdView.estimates()")
        smp = d.execute_script("return window.sdSerial.samples()")
        assert text(d, "st-estimate") == "in the page: mekf (C core, WebAssembly)"
        assert text(d, "st-mode") == "raw"
        assert text(d, "source").startswith("Web Serial")
        k, ang = displayed(d)
    s = np.array([[np.nan if v is None else v for v in row] for row in smp], float)
    assert np.array_equal(s[:, 0], np.arange(1, len(rows) + 1))
    py = np.column_stack([t, gyr, acc, mag])
    assert np.array_equal(np.isnan(s[:, 1:]), np.isnan(py))
    ok = ~np.isnan(py)
    np.testing.assert_allclose(s[:, 1:][ok], py[ok], rtol=float(np.finfo(np.float32).eps), atol=1e-9)
    e = np.array([[np.nan if v is None else v for v in row] for row in est], float)
    assert np.array_equal(e[:, 0], np.arange(1, len(rows) + 1))
    qw = e[:, 1:5]
    fin = np.all(np.isfinite(qh), axis=1)
    assert fin.sum() > 0.9 * len(qh)
    assert np.array_equal(fin, np.all(np.isfinite(qw), axis=1))
    assert np.array_equal(e[:, 5].astype(int), np.asarray(host.flags, int))
    assert quat_angle_deg(qw[fin], qh[fin]).max() <= 1e-4, quat_angle_deg(qw[fin], qh[fin]).max()
    assert angle_err(e[fin, 6:9], eh[fin]).max() <= 1e-4, angle_err(e[fin, 6:9], eh[fin]).max()
    assert np.all(angle_err(ang, eh[k - 1]) <= 0.01), (ang, eh[k - 1])   # printed with 2 decimals
