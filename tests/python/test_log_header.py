"""Logs carry what the next command needs (io/header.py): frame, reference field, units,
rate and axes, written by simulate/record and used by estimate, evaluate, allan and hil."""
import numpy as np
import pytest

from strapdown import io as sio
from strapdown.cli.main import main as cli
from strapdown.errors import InputError
from strapdown.io import serial_protocol as sp
from strapdown.io.header import header_lines
from strapdown.sensors.simulator import simulate


def _sim(tmp_path, *extra):
    p = tmp_path / "sim.csv"
    assert cli(["simulate", "--duration", "20", "-o", str(p), *extra]) == 0
    return p


def test_simulate_writes_the_header_and_the_reader_takes_it(tmp_path, capsys):
    p = _sim(tmp_path, "--frame", "enu")
    head = p.read_text().splitlines()[:6]
    assert head[0] == "# frame: enu" and head[1].startswith("# mag_ref_ned: 17.01406 -6.55404 -13.87684")
    rec = sio.load(p)
    assert rec.frame == "enu" and rec.meta["mag_ref_ned"] == pytest.approx([17.01406, -6.55404, -13.87684])
    assert rec.meta["header"]["rate"] == 40 and rec.meta["header"]["units"]["gyr"] == "rad/s"


def test_estimate_and_evaluate_use_the_logged_frame_and_field(tmp_path, capsys):
    """Without the header an ENU log read as NED and a field taken from the first second
    (declination -21 deg dropped) put yaw 21 deg off; with it evaluate scores ~0.3 deg."""
    p = _sim(tmp_path, "--frame", "enu")
    capsys.readouterr()
    assert cli(["estimate", str(p), "-o", str(tmp_path / "e.csv"), "--filter", "mekf"]) == 0
    out = capsys.readouterr().out
    assert "frame ENU" in out and "17.01 -6.554 -13.88 uT (from the log header)" in out, out
    assert cli(["evaluate", str(p), "--filter", "mekf", "--no-baselines", "--json",
                str(tmp_path / "ev.json")]) == 0
    err = capsys.readouterr().err
    assert "(from the log header)" in err
    import json
    mekf = json.loads((tmp_path / "ev.json").read_text())["mean"]["mekf"]["total_rmse_deg"]
    assert mekf < 2.0, mekf
    # the same log without its header lines: the old 21 deg heading error comes back
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(ln for ln in p.read_text().splitlines() if not ln.startswith("#")))
    assert cli(["evaluate", str(bare), "--filter", "mekf", "--no-baselines", "--frame", "enu",
                "--json", str(tmp_path / "ev2.json")]) == 0
    mekf2 = json.loads((tmp_path / "ev2.json").read_text())["mean"]["mekf"]["total_rmse_deg"]
    assert mekf2 > 10.0, mekf2


def test_an_explicit_option_beats_the_header(tmp_path, capsys):
    p = _sim(tmp_path)
    capsys.readouterr()
    assert cli(["estimate", str(p), "-o", str(tmp_path / "e.csv"), "--filter", "ekf",
                "--mag-ref", "20", "0", "40"]) == 0
    assert "20 0 40 uT (given)" in capsys.readouterr().out


def test_header_rate_and_units_read_by_both_readers(tmp_path, capsys):
    """A log without time stamps whose header gives the rate and units (deg/s): `estimate`
    (whole-file reader) and `allan` (streaming reader) read it the same way."""
    rec = simulate("static", rate=100, duration=30, seed=3)
    p = tmp_path / "norate.csv"
    rows = np.column_stack([np.degrees(rec.gyr), rec.acc, rec.mag])
    p.write_text(header_lines(rate=100, units={"gyr": "deg/s", "acc": "m/s2", "mag": "uT"})
                 + "gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"
                 + "\n".join(",".join(f"{v:.9g}" for v in r) for r in rows) + "\n")
    got = sio.load(p)
    assert got.rate == pytest.approx(100) and np.allclose(got.gyr, rec.gyr, atol=1e-8)
    assert cli(["allan", str(p), "--no-progress", "--columns", "gyr", "-o", str(tmp_path / "a.json")]) == 0
    import json
    a = json.loads((tmp_path / "a.json").read_text())
    assert a["rate"] == pytest.approx(100)


@pytest.mark.parametrize("line, what", [
    ("# frame: up", "is not ned or enu"),
    ("# mag_ref_ned: 20 0", "three finite numbers"),
    ("# rate: fast", "positive number"),
    ("# units: gyr furlongs/s, acc", "expected"),
])
def test_bad_header_line_is_one_line_error(tmp_path, capsys, line, what):
    p = _sim(tmp_path)
    capsys.readouterr()
    text = p.read_text().splitlines()
    p.write_text("\n".join([line] + [t for t in text if not t.startswith("# " + line.split()[1])]))
    with pytest.raises(InputError, match=what):
        sio.load(p)
    assert cli(["estimate", str(p), "-o", str(tmp_path / "e.csv")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and what in err


def test_recorder_header_from_the_boards_configuration(tmp_path):
    """The recorder writes the board's frame and field (CONFIG_ACK, navigation-frame field
    converted back to N E D) and rate; `estimate` then uses them."""
    cfg = dict(sp.default_config(), frame=1, rate_hz=40, mag_ref=[-6.5, 17.0, 13.9])  # ENU
    ack = sp.encode_frame(sp.CONFIG_ACK, 0, 0, bytes([1, 0]) + sp.pack_config(cfg))
    conv = sp.SampleConverter()
    for fr in sp.Decoder().feed(ack):
        conv.update(fr)
    p = tmp_path / "rec.csv"
    with open(p, "w") as fh:
        w = sp.LogWriter(fh, conv=conv)
        for i in range(20):
            w.write({"t": i * 0.025, "gyr": [0.0, 0, 0], "acc": [0, 0, -9.8], "mag": [20.0, 1.0, 40.0],
                     "seq": i, "status": 0, "missed": 0})
    rec = sio.load(p)
    assert rec.frame == "enu"
    assert rec.meta["mag_ref_ned"] == pytest.approx([17.0, -6.5, -13.9], abs=1e-5)
    assert rec.meta["header"]["rate"] == 40 and "SEN-10724" in rec.meta["header"]["axes"]
