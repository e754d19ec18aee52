"""Faults on the simulated board (simavr): the watchdog resets a board that stops
looping and the reset is reported and counted; every sample started late counts as
missed, not only skipped ticks; rates the timer cannot make are refused by the board
and by the host."""
import struct

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strapdown.board import session as C
from strapdown.cli.main import main
from strapdown.io import serial_protocol as sp


def traj(path, seconds, moving=True):
    t = np.arange(0.0, seconds, 1 / 200.0)
    ang = np.column_stack([0.5 * np.sin(0.9 * t), 0.3 * np.sin(1.3 * t), 0.8 * t]) if moving else \
        np.tile([0.4, -0.15, 0.3], (len(t), 1))
    C.traj_csv(path, t, Rotation.from_euler("ZYX", ang[:, ::-1] if moving else ang))
    return path


def run(mode, tmp_path, uart_in, seconds=3.0, moving=True, reset_at=None):
    tr = traj(tmp_path / "t.csv", seconds, moving)
    return C.run_harness(mode, tr, uart_in, tmp_path, reset_at)


def test_watchdog_reset_is_reported_and_counted(tmp_path, built, capsys):
    """The watchdog self-test command stops the loop: the watchdog restarts the board
    (HELLO: reset cause watchdog, counter 1), it streams again within 1 s, and the
    recorder counts the reset. Without wdt_enable in setup() the board hangs for good and
    no second HELLO comes (tried)."""
    cfg = sp.config_frame({"mode": "ekf", "rate_hz": 50, "mag_ref": C.SIM_MAG_REF})
    data = run("ekf", tmp_path, cfg + sp.cmd_frame(sp.CMD_WDT_TEST), seconds=3.0)
    dec = sp.Decoder()
    frames = dec.feed(data)
    hellos = [f for f in frames if f.type == sp.HELLO]
    assert [h.fields["reset_cause"] for h in hellos] == ["power-on", "watchdog"]
    assert [h.fields["wdt_resets"] for h in hellos] == [0, 1]
    assert dec.resets == 1
    # from the last frame before the hang to the first sample after the reset
    i = frames.index(hellos[1])
    t_hang = frames[i - 1].t_us * 1e-6
    first_est = next(f for f in frames[i:] if f.type == sp.EST)
    assert 0.4 < (first_est.t_us * 1e-6) + (0.5 - t_hang) < 1.0  # WDTO_500MS + boot, <= 1 s
    st = [f.fields for f in frames[i:] if f.type == sp.STATUS]
    assert st and st[-1]["reset"] == sp.RST_WATCHDOG and st[-1]["wdt_resets"] == 1
    cap = tmp_path / "uart.bin"
    cap.write_bytes(data)
    out = tmp_path / "rec.csv"
    assert main(["record", "--input", str(cap), "-o", str(out)]) == 0
    cap_out = capsys.readouterr()
    assert "board resets 1 (watchdog 1)" in cap_out.out
    assert "reset by its watchdog" in cap_out.err


def late_from_stamps(t_us, rate):
    """Missed samples from the board's own sample stamps: ticks are T apart from the
    first sample's; a sample stamped more than LATE_US after its tick, or a tick without
    a sample, is missed."""
    T = 1e6 / rate
    t = np.asarray(t_us, float) - t_us[0]
    n = np.floor((t + 100.0) / T)  # the tick each sample belongs to
    lateness = t - n * T
    skipped = int(np.sum(np.diff(n) - 1))
    return int(np.sum(lateness > sp.LATE_US)) + skipped, skipped


def test_late_samples_are_counted(tmp_path, built):
    """ekf_rw at 125 Hz on the board: the loop (reads at 400 kHz, step ~6.5 ms, frame)
    takes more than the 8 ms period, so samples start late. The board's missed counter
    equals the count from its own time stamps (late > 200 us, or skipped), which is well
    above the ticks skipped entirely (what it counted before). Counting only skipped
    ticks fails the first assertion (tried)."""
    cfg = sp.config_frame({"mode": "ekf_rw", "rate_hz": 125, "mag_ref": C.SIM_MAG_REF})
    data = run("ekf_rw", tmp_path, cfg, seconds=4.0)
    frames = sp.Decoder().feed(data)
    est = [f for f in frames if f.type == sp.EST]
    assert len(est) > 300
    host_late, skipped = late_from_stamps([f.t_us for f in est], 125)
    board = est[-1].fields["missed"]
    assert host_late > skipped + 50  # late samples, not only skipped ticks
    # the first sample's own latency is the reference: allow a couple either way
    assert abs(board - host_late) <= max(3, 0.05 * host_late), (board, host_late, skipped)
    st = [f.fields for f in frames if f.type == sp.STATUS][-1]
    assert st["skipped"] <= st["late"]


def test_rates_the_timer_cannot_make_are_refused(tmp_path, built, capsys):
    """1..3 Hz (the 16-bit Timer1 overflows at prescaler 64) are refused: the host
    before sending (one-line error), the board when sent anyway (CONFIG_ACK says why,
    the board runs on its defaults at 50 Hz)."""
    for r in (1, 2, 3):
        assert not sp.rate_ok(r)
        with pytest.raises(sp.InputError, match="timer cannot make"):
            sp.config_frame({"rate_hz": r})
    p = tmp_path / "cfg.json"
    p.write_text('{"mode": "ekf", "rate_hz": 2}')
    assert main(["record", "--input", str(p), "-o", str(tmp_path / "x.csv"), "--config",
                 str(p)]) == 2
    assert "timer cannot make" in capsys.readouterr().err
    # sent anyway (bytes built by hand): the board refuses
    c = sp.default_config()
    pl = struct.pack("<BBHBB", sp.MODES["ekf"], 0, 3, 0, 0) + sp.pack_config(c)[6:]
    data = run("ekf", tmp_path, sp.encode_frame(sp.CONFIG, 0, 0, pl), seconds=2.0)
    frames = sp.Decoder().feed(data)
    ack = next(f.fields for f in frames if f.type == sp.CONFIG_ACK)
    assert ack["result"] == "rate the timer cannot make" and ack["source"] == "default"
    assert ack["rate_hz"] == 50
    est = [f.t_us for f in frames if f.type in (sp.EST, sp.RAW)]
    assert np.allclose(np.diff(est), 20000, atol=30)
    st = [f.fields for f in frames if f.type == sp.STATUS]
    assert st[-1]["rx_bad"] >= 1 and st[-1]["cfg_src"] == "default"
