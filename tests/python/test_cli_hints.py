"""The small things a user trips on: each message checked for its cause."""
import json

import numpy as np

from strapdown.analysis import evaluate as ev_mod
from strapdown.cli.main import main as cli
from strapdown.recording import write_csv
from strapdown.sensors.simulator import simulate


def test_z_up_sensor_in_an_ned_run_gets_the_frame_hint(xio_csv, tmp_path, capsys):
    """The x-io log reads +1 g on z at rest: read as NED its roll sits at +-180 deg."""
    assert cli(["estimate", str(xio_csv), "-o", str(tmp_path / "e.csv")]) == 0
    out = capsys.readouterr().out
    assert "z axis points up" in out and "pass --frame enu" in out, out
    assert cli(["estimate", str(xio_csv), "-o", str(tmp_path / "e.csv"), "--frame", "enu"]) == 0
    assert "z axis points" not in capsys.readouterr().out
    # a z-down simulated log in NED: no hint
    p = tmp_path / "s.csv"
    write_csv(simulate("static", rate=50, duration=3, seed=1), p)
    assert cli(["estimate", str(p), "-o", str(tmp_path / "e.csv")]) == 0
    assert "z axis points" not in capsys.readouterr().out


def test_noise_file_given_as_mag_cal_says_what_it_is(tmp_path, capsys):
    p = tmp_path / "s.csv"
    write_csv(simulate("static", rate=50, duration=3, seed=1), p)
    noise = tmp_path / "allan.json"
    noise.write_text(json.dumps({"rate": 50, "gyr": {}}))
    assert cli(["estimate", str(p), "-o", str(tmp_path / "e.csv"), "--mag-cal", str(noise)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("not a magnetometer calibration (no hard_iron or soft_iron: `strapdown "
                        "magcal` writes one)"), err
    assert "'hard_iron'" not in err


def test_evaluate_says_which_baselines_are_missing(tmp_path, capsys, monkeypatch):
    p = tmp_path / "s.csv"
    write_csv(simulate("paper", rate=50, duration=10, seed=1), p)
    monkeypatch.setattr(ev_mod, "available_baselines", lambda: [])
    assert cli(["evaluate", str(p), "--filter", "mekf"]) == 0
    err = capsys.readouterr().err
    assert "baseline(s) not installed, not compared: vqf, imufusion" in err, err
    assert cli(["evaluate", str(p), "--filter", "mekf", "--no-baselines"]) == 0
    assert "not installed" not in capsys.readouterr().err


def test_hil_without_sources_names_the_way_forward(tmp_path, capsys, monkeypatch):
    from strapdown.board import firmware
    monkeypatch.setattr(firmware, "REPO", tmp_path)  # an installed package: no mk/firmware.mk
    p = tmp_path / "s.csv"
    write_csv(simulate("paper", rate=50, duration=2, seed=1), p)
    assert cli(["hil", str(p), "-o", str(tmp_path / "h.csv")]) == 2
    err = capsys.readouterr().err
    assert "point STRAPDOWN_REPO at one" in err and len(err.strip().splitlines()) == 1, err


def test_record_progress_has_no_carriage_return_when_piped(tmp_path, capsys):
    """Progress to a pipe or file: plain lines, no '\\r' (a terminal gets the redrawn line)."""
    from strapdown.cli.record import Recorder
    rec = Recorder(None, progress=True)
    rec._last_print = -1e9
    rec.show()
    err = capsys.readouterr().err
    assert err.endswith("\n") and "\r" not in err and err.startswith("0 rows"), repr(err)
    rec.show()  # throttled: not again within 10 s
    assert capsys.readouterr().err == ""
    assert np.isfinite(rec._last_print)


def test_a_log_without_time_stamps_is_told_about_the_rate(tmp_path, capsys):
    p = tmp_path / "notime.csv"
    rec = simulate("static", rate=50, duration=2, seed=1)
    rows = np.column_stack([rec.gyr, rec.acc, rec.mag])
    p.write_text("gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"
                 + "\n".join(",".join(f"{v:.6g}" for v in r) for r in rows) + "\n")
    assert cli(["estimate", str(p), "-o", str(tmp_path / "e.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("no time column (found: gyr_x, gyr_y, gyr_z, acc_x, acc_y, acc_z, mag_x, "
                        "mag_y, mag_z): give --rate HZ"), err
    assert cli(["estimate", str(p), "-o", str(tmp_path / "e.csv"), "--rate", "50"]) == 0
