"""Files the tools write appear whole or not at all; an interrupt is one line
and exit 130; the public API is discoverable and prints readably."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import strapdown
from strapdown.io.atomic import atomic_path, atomic_write


def test_atomic_write_keeps_the_previous_file_on_interrupt(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text("previous\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(out) as fh:
            fh.write("half a row")
            raise KeyboardInterrupt
    assert out.read_text() == "previous\n"
    assert os.listdir(tmp_path) == ["out.csv"]  # no partial file left beside it
    with atomic_write(out) as fh:
        fh.write("new\n")
    assert out.read_text() == "new\n" and os.listdir(tmp_path) == ["out.csv"]


def test_atomic_path_keeps_the_suffix_for_matplotlib(tmp_path):
    with atomic_path(tmp_path / "fig.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp.name.startswith(".")
        tmp.write_bytes(b"x")
    assert (tmp_path / "fig.png").read_bytes() == b"x"


def test_interrupted_estimate_leaves_the_previous_output(tmp_path):
    # Ctrl-C (SIGINT) while `estimate` runs, wherever it lands (imports, reading,
    # filtering, writing): one line, exit 130, the previous output untouched.
    # (Where the signal lands is not controlled: the rename itself is tested above.)
    from strapdown.recording import write_csv
    from strapdown.sensors import simulate
    rec = simulate("random", rate=200.0, duration=600.0, seed=1)
    log = tmp_path / "log.csv"
    write_csv(rec, log)
    out = tmp_path / "est.csv"
    out.write_text("previous\n")
    interrupted = 0
    for delay in (0.3, 2.5):
        p = subprocess.Popen([sys.executable, "-m", "strapdown.cli.main", "estimate", str(log),
                              "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
        if p.returncode == 0:  # finished before the signal: nothing to check this time
            out.write_text("previous\n")
            continue
        assert p.returncode == 130, err
        assert err.strip().count("\n") == 0 and "interrupted" in err and "Traceback" not in err
        assert out.read_text() == "previous\n"
        assert sorted(os.listdir(tmp_path)) == ["est.csv", "log.csv"]
        interrupted += 1
    assert interrupted, "estimate finished before every signal: make the log longer"


def test_interrupt_during_start_up_is_one_line(monkeypatch, capsys):
    from strapdown.cli import main as cli

    def boom(name):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "_load", boom)
    assert cli.main(["estimate", "x.csv"]) == 130
    err = capsys.readouterr().err
    assert err == "strapdown estimate: interrupted\n"


def test_public_api_is_discoverable_and_prints_readably():
    assert {"allan_deviation", "estimate", "FILTERS", "Recording"} <= set(dir(strapdown))
    res = strapdown.allan_deviation(np.random.default_rng(0).standard_normal((2000, 2)), rate=50.0)
    text = repr(res)
    assert text.startswith("AllanResult(2 channels") and "2000 samples at 50 Hz" in text
    assert len(text) < 200


def test_figure_lines_unwrapped_together():
    # roll near +-180 (a z-up sensor read as NED) and a spinning yaw: each line is
    # drawn relative to the truth, so a filter that agrees is drawn on top of it,
    # never 360 deg away and never flipping sample to sample
    from strapdown.plots import near_reference, unwrap_deg, wrap_deg
    t = np.linspace(0, 60, 3000)
    truth = wrap_deg(179.5 + np.sin(t))
    est = wrap_deg(truth + np.random.default_rng(0).normal(0, 1.0, t.size))
    ref = unwrap_deg(truth)
    drawn = near_reference(est, ref)
    assert np.max(np.abs(drawn - ref)) < 10
    assert np.max(np.abs(np.diff(drawn))) < 15           # no +-360 flips
    assert np.max(np.abs(np.diff(est))) > 300            # the raw angles do flip
    yaw = wrap_deg(20 * t)
    far = wrap_deg(yaw + 3.0)
    assert np.allclose(near_reference(far, unwrap_deg(yaw)) - unwrap_deg(yaw), 3.0)


def test_plot_name_without_suffix_and_early_filter_check(tmp_path, capsys):
    # --plot fig writes fig.png and says so; a bad --filter is refused before the
    # input is read (here the input does not even exist)
    from strapdown.cli.main import main
    from strapdown.recording import write_csv
    from strapdown.sensors import simulate
    log = tmp_path / "log.csv"
    write_csv(simulate("paper", rate=50.0, duration=20.0, seed=0), log)
    assert main(["estimate", str(log), "-o", str(tmp_path / "e.csv"), "--plot",
                 str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert f"figure -> {tmp_path / 'fig.png'}" in out
    assert (tmp_path / "fig.png").stat().st_size > 10000
    assert not [p for p in os.listdir(tmp_path) if "partial" in p]
    assert main(["estimate", str(tmp_path / "missing.csv"), "-o", str(tmp_path / "x.csv"),
                 "--filter", "bogus"]) == 2
    err = capsys.readouterr().err
    assert "unknown filter 'bogus'" in err and "mekf" in err and "no such file" not in err
