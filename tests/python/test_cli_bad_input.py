"""Every subcommand against bad input: one line on stderr and exit 2 (or the bad part
skipped and counted), never a traceback, a hang, a NaN that spreads or a usage dump."""
import subprocess
import sys
import warnings

import numpy as np
import pytest

from strapdown import io as sio
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.recording import Recording, write_csv
from strapdown.sensors import simulate

HEAD = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"


def run(capsys, *args):
    """main() in-process: (exit code, stdout, stderr); argparse's exits included."""
    try:
        code = main([str(a) for a in args])
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, command):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (code, err)
    assert "Traceback" not in err and "usage:" not in err, err
    assert lines and lines[-1].startswith(f"strapdown{' ' + command if command else ''}: error:"), err
    assert "\ufffd" not in err and "\x00" not in err, err  # no raw bytes of a binary file


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A short simulated log with truth, and its lines."""
    d = tmp_path_factory.mktemp("good")
    path = d / "good.csv"
    write_csv(simulate("paper", rate=40, duration=10, seed=3), path)
    return path


def _variant(tmp_path, good, name, edit):
    text = good.read_text().splitlines()
    head = [ln for ln in text if ln.startswith("#")]  # the '# key: value' lines stay as they are
    lines = [ln for ln in text if not ln.startswith("#")]
    rows = [ln.split(",") for ln in lines[1:]]
    edit(rows)
    p = tmp_path / name
    p.write_text("\n".join(head + [lines[0]]) + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    return p


# ---- bad files, every command that reads a log ---------------------------------------------

def _bad_files(tmp_path, good):
    lines = [ln for ln in good.read_text().splitlines() if not ln.startswith("#")]
    files = {}
    (tmp_path / "empty.csv").write_text("")
    files["empty"] = tmp_path / "empty.csv"
    (tmp_path / "header.csv").write_text(lines[0] + "\n")
    files["header only"] = tmp_path / "header.csv"
    (tmp_path / "binary.csv").write_bytes(np.random.default_rng(0).bytes(4000))
    files["binary"] = tmp_path / "binary.csv"
    (tmp_path / "cols.csv").write_text("t,gyr_x,gyr_y\n0,0,0\n0.1,0,0\n")
    files["missing columns"] = tmp_path / "cols.csv"
    files["text in numbers"] = _variant(tmp_path, good, "text.csv", lambda r: r[5].__setitem__(2, "abc"))

    def backwards(r):
        r[10][0], r[11][0] = r[11][0], r[10][0]
    files["time backwards"] = _variant(tmp_path, good, "back.csv", backwards)

    def frozen(r):
        for row in r:
            row[0] = "0"
    files["time does not advance"] = _variant(tmp_path, good, "frozen.csv", frozen)
    (tmp_path / "adir").mkdir()
    files["directory"] = tmp_path / "adir"
    files["missing"] = tmp_path / "nope.csv"
    return files


@pytest.mark.parametrize("command", ["estimate", "magcal", "evaluate", "hil", "allan"])
def test_bad_files_one_line_exit_2(tmp_path, good, capsys, command):
    out = tmp_path / "out.csv"
    extra = {"estimate": ["-o", out], "magcal": ["-o", tmp_path / "c.json"],
             "evaluate": ["--no-baselines"], "hil": ["-o", out, "--no-build"],
             "allan": ["--no-progress"]}[command]
    for what, path in _bad_files(tmp_path, good).items():
        code, _, err = run(capsys, command, path, *extra)
        assert_one_line_error(code, err, command)
        if what == "binary":
            assert "binary" in err
        if what == "time does not advance" and command != "allan":
            assert "does not advance" in err
    assert not out.exists()


def test_directory_and_one_row_messages_name_the_problem(tmp_path, good, capsys):
    d = tmp_path / "adir"
    d.mkdir()
    code, _, err = run(capsys, "allan", d)
    assert_one_line_error(code, err, "allan")
    assert "is a directory" in err
    one = tmp_path / "one.csv"
    one.write_text("\n".join([ln for ln in good.read_text().splitlines() if not ln.startswith('#')][:2]) + "\n")
    code, _, err = run(capsys, "allan", one, "--no-progress")
    assert_one_line_error(code, err, "allan")
    assert "does not advance" in err and "--rate" in err
    code, _, err = run(capsys, "hil", one, "-o", tmp_path / "h.csv", "--no-build")
    assert_one_line_error(code, err, "hil")
    assert "at least 2" in err and "/tmp" not in err.split("error:")[1][:20]


# ---- outputs that cannot be written: refused before any work ---------------------------------

def test_unwritable_outputs(tmp_path, good, capsys):
    nodir = tmp_path / "no" / "such"
    adir = tmp_path / "adir"
    adir.mkdir()
    static = tmp_path / "static.csv"
    write_csv(simulate("static", rate=100, duration=30, seed=1), static)
    cases = [
        ["estimate", good, "-o", nodir / "x.csv"],
        ["estimate", good, "-o", adir],
        ["estimate", good, "-o", tmp_path / "ok.csv", "--plot", nodir / "x.png"],
        ["simulate", "-o", nodir / "x.csv"],
        ["field", "--lat", "10", "--lon", "10", "--json", nodir / "f.json"],
        ["magcal", good, "-o", nodir / "c.json", "--force"],
        ["magcal", good, "-o", tmp_path / "c.json", "--header", nodir / "c.h", "--force"],
        ["allan", static, "--no-progress", "-o", nodir / "a.json"],
        ["allan", static, "--no-progress", "--kalibr", adir],
        ["allan", static, "--no-progress", "--plot", nodir / "a.png"],
        ["evaluate", good, "--no-baselines", "--json", nodir / "e.json"],
        ["evaluate", good, "--no-baselines", "--plot", nodir / "e.png"],
        ["hil", good, "-o", nodir / "h.csv", "--no-build"],
        ["record", "--input", good, "-o", nodir / "r.csv"],
    ]
    for args in cases:
        code, _, err = run(capsys, *args)
        assert_one_line_error(code, err, args[0])
        assert "cannot write" in err, (args, err)
    assert not (tmp_path / "ok.csv").exists()  # refused before the filters ran
    assert not (tmp_path / "c.json").exists()


def test_demo_refuses_before_writing(tmp_path, capsys):
    out = tmp_path / "d"
    code, _, err = run(capsys, "demo", "-o", out, "--seed", "-1")
    assert_one_line_error(code, err, "demo")
    assert not out.exists()
    f = tmp_path / "afile"
    f.write_text("x")
    code, _, err = run(capsys, "demo", "-o", f)
    assert_one_line_error(code, err, "demo")
    assert "not a directory" in err


# ---- invalid options -----------------------------------------------------------------------

def test_invalid_rate_for_a_log_without_time(tmp_path, capsys):
    p = tmp_path / "notime.csv"
    p.write_text("gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"
                 + "0,0,0,0,0,-9.81,20,0,40\n" * 50)
    for bad in ("-1", "0", "nan", "inf"):
        code, _, err = run(capsys, "estimate", p, "-o", tmp_path / "o.csv", "--rate", bad)
        assert_one_line_error(code, err, "estimate")
        assert "--rate must be a positive" in err, err
    code, _, err = run(capsys, "estimate", p, "-o", tmp_path / "o.csv", "--rate", "40")
    assert code == 0 and "RuntimeWarning" not in err, err


@pytest.mark.parametrize("args", [
    ["estimate", "{good}", "-o", "{tmp}/o.csv", "--mag-ref", "0", "0", "0"],
    ["estimate", "{good}", "-o", "{tmp}/o.csv", "--mag-ref", "nan", "0", "0"],
    ["estimate", "{good}", "-o", "{tmp}/o.csv", "--lat", "200", "--lon", "0"],
    ["estimate", "{good}", "-o", "{tmp}/o.csv", "--gyr-unit", "furlong"],  # argparse: one line too
    ["estimate", "{good}", "-o", "{tmp}/o.csv", "--rate", "abc"],
    ["simulate", "-o", "{tmp}/s.csv", "--rate", "nan"],
    ["simulate", "-o", "{tmp}/s.csv", "--rate", "-1"],
    ["simulate", "-o", "{tmp}/s.csv", "--duration", "abc"],
    ["simulate", "-o", "{tmp}/s.csv", "--mag-ref", "0", "0", "0"],
    ["simulate", "-o", "{tmp}/s.csv", "--soft-iron", "0", "0", "0", "0", "0", "0", "0", "0", "0"],
    ["field", "--lat", "200", "--lon", "0"],
    ["field", "--lat", "abc", "--lon", "0"],
    ["field", "--lat", "10"],
    ["hil", "{good}", "-o", "{tmp}/h.csv", "--no-build", "--mag-ref", "nan", "0", "0"],
    ["hil", "{good}", "-o", "{tmp}/h.csv", "--no-build", "--mag-offset", "inf", "0", "0"],
    ["hil", "{good}", "-o", "{tmp}/h.csv", "--no-build", "--mag-soft", *["0"] * 9],
    ["hil", "{good}", "-o", "{tmp}/h.csv", "--no-build", "--rate", "nan"],
    ["record", "--input", "{good}", "-o", "{tmp}/r.csv", "--duration", "nan"],
    ["nosuch"],
    ["estimate"],
])
def test_invalid_options_one_line_exit_2(tmp_path, good, capsys, args):
    args = [a.format(good=good, tmp=tmp_path) for a in args]
    code, _, err = run(capsys, *args)
    assert_one_line_error(code, err, None if args[0] == "nosuch" else args[0])
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())


def test_no_command_and_unknown_command_as_a_process():
    p = subprocess.run([sys.executable, "-m", "strapdown.cli.main"], capture_output=True, text=True)
    assert p.returncode == 2 and "simulate" in p.stdout
    assert p.stderr.strip().count("\n") == 0 and "no command" in p.stderr
    p = subprocess.run([sys.executable, "-m", "strapdown.cli.main", "nosuch"], capture_output=True,
                       text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "invalid choice" in p.stderr


# ---- JSON inputs that are not JSON -----------------------------------------------------------

def test_binary_json_inputs(tmp_path, good, capsys):
    junk = tmp_path / "junk.json"
    junk.write_bytes(bytes(range(128, 256)) * 8)
    for args in (["estimate", good, "-o", tmp_path / "o.csv", "--mag-cal", junk],
                 ["estimate", good, "-o", tmp_path / "o.csv", "--noise", junk],
                 ["simulate", "-o", tmp_path / "s.csv", "--noise", junk]):
        code, _, err = run(capsys, *args)
        assert_one_line_error(code, err, args[0])
        assert "binary" in err


def test_multiline_library_error_stays_on_one_line(tmp_path, capsys):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("garbage: [\n")
    code, _, err = run(capsys, "estimate", bag, "-o", tmp_path / "o.csv")
    assert_one_line_error(code, err, "estimate")
    assert err.count("\n") == 1


# ---- timestamps: duplicates counted, frozen time refused -------------------------------------

def test_duplicate_timestamps_counted_and_rate_finite(tmp_path, good, capsys):
    def dup(r):
        for i in range(10, len(r), 7):
            r[i][0] = r[i - 1][0]
    p = _variant(tmp_path, good, "dup.csv", dup)
    rec = sio.load(p)
    assert rec.meta["duplicate_times"] == len(range(10, len(rec), 7))
    assert "duplicate timestamp(s)" in sio.summary(rec)
    code, out, err = run(capsys, "estimate", p, "-o", tmp_path / "o.csv")
    assert code == 0 and "duplicate timestamp" in out, err
    # mostly repeated times: the median step is 0, the rate is the mean over the span
    r = Recording(np.array([0.0, 0.0, 0.0, 1.0]), *[np.zeros((4, 3))] * 3)
    assert r.rate == pytest.approx(3.0)


# ---- units ---------------------------------------------------------------------------------

def test_unit_hints(tmp_path, good, capsys):
    code, out, _ = run(capsys, "estimate", good, "-o", tmp_path / "o.csv", "--acc-unit", "g")
    assert code == 0 and "drop --acc-unit g" in out
    p = tmp_path / "deg.csv"
    p.write_text(HEAD + "".join(f"{k * 0.01},90,45,30,0,0,-9.81,20,0,40\n" for k in range(50)))
    # the library names its own keyword, the command line its flag (no CLI text in the library)
    ws = sio.load(p).meta["warnings"]
    assert any("pass gyr_unit=deg/s" in w for w in ws) and not any("--" in w for w in ws), ws
    code, out, _ = run(capsys, "estimate", p, "-o", tmp_path / "o.csv")
    assert code == 0 and "if it is in deg/s, pass --gyr-unit deg/s" in out, out
    static = tmp_path / "static_g.csv"
    rec = simulate("static", rate=100, duration=30, seed=2)
    rec.acc = rec.acc / 9.80665
    write_csv(rec, static)
    code, _, err = run(capsys, "allan", static, "--no-progress", "--columns", "acc")
    # the one hint (io._checks.acc_in_g_hint); allan has no unit flags: the header's label
    assert code == 0 and "if it is in g, label the column in the header: 'acc_x (g)'" in err, err
    code, _, err = run(capsys, "evaluate", static, "--no-baselines", "--filter", "triad")
    assert code == 0 and "warning: accelerometer norm" in err, err


def test_latin1_header_units(tmp_path):
    p = tmp_path / "latin.csv"
    p.write_bytes("Time (s),Gyroscope X (\xb0/s),Gyroscope Y (\xb0/s),Gyroscope Z (\xb0/s),ax,ay,az,"
                  "mx,my,mz\n0,180,0,0,0,0,-9.8,20,0,40\n0.01,180,0,0,0,0,-9.8,20,0,40\n"
                  .encode("latin-1"))
    rec = sio.load(p)
    assert rec.meta["units"]["gyr"] == "deg/s" and rec.gyr[0, 0] == pytest.approx(np.pi)


# ---- allan --------------------------------------------------------------------------------

def test_allan_bad_records_and_options(tmp_path, capsys):
    rng = np.random.default_rng(0)
    n = 4000
    x = rng.normal(size=(n, 9)) * 0.01 + [0, 0, 0, 0, 0, -9.8, 20, 0, 40]
    x[:, 2] = 0.0  # a stuck axis
    p = tmp_path / "stuck.csv"
    np.savetxt(p, np.column_stack([np.arange(n) / 100.0, x]), delimiter=",",
               header=HEAD.strip(), comments="")
    code, _, err = run(capsys, "allan", p, "--no-progress")
    assert_one_line_error(code, err, "allan")
    assert "gyr_z" in err and "--columns gyr_x,gyr_y,acc_x" in err
    x[:, 2] = rng.normal(size=n) * 0.01
    np.savetxt(p, np.column_stack([np.arange(n) / 100.0, x]), delimiter=",",
               header=HEAD.strip(), comments="")
    short = tmp_path / "short.csv"
    short.write_text("\n".join(p.read_text().splitlines()[:20]) + "\n")
    code, _, err = run(capsys, "allan", short, "--no-progress", "-o", tmp_path / "s.json")
    assert_one_line_error(code, err, "allan")
    assert "too short" in err and not (tmp_path / "s.json").exists()
    for opt in (["--memory", "nan"], ["--threads", "0"], ["--scale", "abc"],
                ["--inflate", "nan", "-o", tmp_path / "a.json"]):
        code, _, err = run(capsys, "allan", p, "--no-progress", *opt)
        assert_one_line_error(code, err, "allan")
    assert not (tmp_path / "a.json").exists()
    empty = tmp_path / "e.npy"
    empty.write_bytes(b"")
    code, _, err = run(capsys, "allan", empty, "--rate", "100")
    assert_one_line_error(code, err, "allan")
    code, out, err = run(capsys, "allan", p, "--no-progress")
    assert code == 0, err


# ---- magcal, evaluate, record --------------------------------------------------------------

def test_magcal_three_samples(tmp_path, good, capsys):
    p = tmp_path / "three.csv"
    p.write_text("\n".join([ln for ln in good.read_text().splitlines() if not ln.startswith('#')][:4]) + "\n")
    code, _, err = run(capsys, "magcal", p, "-o", tmp_path / "c.json")
    assert_one_line_error(code, err, "magcal")
    assert "at least" in err and not (tmp_path / "c.json").exists()


def test_evaluate_without_truth(tmp_path, capsys):
    p = tmp_path / "noq.csv"
    write_csv(Recording(np.arange(20) * 0.02, np.zeros((20, 3)), np.tile([0, 0, -9.81], (20, 1)),
                        np.tile([20.0, 0, 40], (20, 1))), p)
    code, _, err = run(capsys, "evaluate", p, "--no-baselines")
    assert_one_line_error(code, err, "evaluate")
    assert "reference quaternion" in err


def test_baselines_get_no_free_fall_for_leading_nan():
    from strapdown.analysis.evaluate import _clean
    a = np.array([[np.nan] * 3, [np.nan] * 3, [0, 0, 9.8], [np.nan] * 3, [1, 0, 9.8]])
    np.testing.assert_array_equal(_clean(a), [[0, 0, 9.8]] * 4 + [[1, 0, 9.8]])


@pytest.mark.parametrize("data", [b"", bytes(np.random.default_rng(5).integers(0, 256, 5000,
                                                                             dtype=np.uint8))])
def test_record_input_without_frames(tmp_path, capsys, data):
    src = tmp_path / "uart.bin"
    src.write_bytes(data)
    out = tmp_path / "r.csv"
    code, _, err = run(capsys, "record", "--input", src, "-o", out, "--quiet")
    assert_one_line_error(code, err, "record")
    assert "no data frames" in err and not out.exists()  # no empty CSV left to be mistaken for a log


# ---- hil: NaN rows are filled from their neighbours and counted ------------------------------

def test_hil_board_samples_fill_nan_and_drop_repeated_times():
    from strapdown.board.compare import board_samples
    t = np.array([0.0, 0.1, 0.1, 0.2, 0.3])
    gyr = np.array([[0, 0, 0], [1, 1, 1], [9, 9, 9], [np.nan] * 3, [3, 3, 3]], float)
    acc = np.tile([0, 0, -9.8], (5, 1))
    mag = np.tile([20.0, 0, 40], (5, 1))
    q = np.tile([1.0, 0, 0, 0], (5, 1))
    rec, notes = board_samples(Recording(t, gyr, acc, mag, q, meta={"source": "x"}))
    np.testing.assert_array_equal(rec.t, [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(rec.gyr, [[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3]])
    assert rec.q_ref.shape == (4, 4) and np.all(np.isfinite(rec.gyr))
    assert any("1 sample(s) with NaN" in n for n in notes)
    assert any("1 repeated timestamp(s)" in n for n in notes)
    with pytest.raises(InputError, match="no finite mag"):
        board_samples(Recording(t, gyr, acc, np.full((5, 3), np.nan), q, meta={}))


def test_hil_nan_rows_end_to_end(tmp_path, good, capsys, built):
    lines = good.read_text().splitlines()[:81]
    rows = [ln.split(",") for ln in lines[1:]]
    for r in rows[20:30]:
        r[1:10] = ["nan"] * 9
    p = tmp_path / "nan.csv"
    p.write_text(lines[0] + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    out = tmp_path / "h.csv"
    code, _, err = run(capsys, "hil", p, "-o", out, "--no-build", "--mag-ref", "18", "0", "-14")
    assert code == 0, err
    assert "10 sample(s) with NaN interpolated" in err
    data = np.loadtxt([ln for ln in out.read_text().splitlines() if not ln.startswith("#")][1:],
                      delimiter=",")
    acc = data[:, 4:7]
    # the board read the interpolated trajectory: never an all-zero (NaN-cast) accelerometer
    assert np.all(np.linalg.norm(acc, axis=1) > 5.0) and np.all(np.isfinite(data))


def test_record_config_with_nan_is_refused(tmp_path, capsys):
    cfg = tmp_path / "cfg.json"
    cfg.write_text('{"mag_ref": [NaN, 0, 0]}')
    src = tmp_path / "uart.bin"
    src.write_bytes(b"")
    code, _, err = run(capsys, "record", "--input", src, "-o", tmp_path / "r.csv", "--config", cfg)
    assert_one_line_error(code, err, "record")
    assert "finite" in err


def test_allan_raw_floats_with_nan_one_line(tmp_path, capsys):
    a = np.random.default_rng(2).normal(size=(2000, 6)).astype("<f4")
    a.view("<u4")[51, 4] = 0x7FA00000  # a signalling NaN: numpy's cast warns on it
    p = tmp_path / "log.f32"
    p.write_bytes(a.tobytes())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a stray RuntimeWarning would be a second stderr line
        code, _, err = run(capsys, "allan", p, "--channels", "6", "--rate", "100", "--no-progress")
    assert_one_line_error(code, err, "allan")
    assert "non-finite" in err and "sample 51" in err


def test_same_bad_row_same_words_in_allan_and_estimate(tmp_path, capsys):
    # the Allan stream and the estimation reader report a bad cell identically:
    # the file's line number, the 1-based column, the text
    good = tmp_path / "g.csv"
    write_csv(simulate("static", rate=50.0, duration=2.0, seed=0), good)
    lines = [ln for ln in good.read_text().splitlines() if not ln.startswith('#')]
    cells = lines[50].split(",")
    cells[2] = "abc"
    lines[50] = ",".join(cells)
    bad = tmp_path / "b.csv"
    bad.write_text("\n".join(lines) + "\n")
    msgs = []
    for cmd in (["allan", str(bad), "-o", str(tmp_path / "a.json")],
                ["estimate", str(bad), "-o", str(tmp_path / "e.csv")]):
        assert main(cmd) == 2
        msgs.append(capsys.readouterr().err.split("error: ", 1)[1])
    assert msgs[0] == msgs[1] == "b.csv: line 51, column 3: not a number: 'abc'\n"


@pytest.mark.parametrize("case", ["not_a_number", "short_row", "nan_time", "backwards"])
def test_same_bad_line_through_estimate_allan_and_load(tmp_path, capsys, monkeypatch, case):
    # one bad row in a log with its '# key: value' head, a comment and a blank line in
    # the data: `strapdown estimate` (streamed, in chunks of 64 rows), `strapdown allan`
    # and strapdown.io.load name the same line, the one an editor shows the row on
    # (counting data rows instead, or forgetting the comment lines, fails here)
    import re
    good = tmp_path / "g.csv"
    write_csv(simulate("static", rate=50.0, duration=4.0, seed=0), good)
    text = good.read_text().splitlines()
    head = next(i for i, ln in enumerate(text) if not ln.startswith("#"))
    text[head + 80:head + 80] = ["# operator note", ""]  # lines head + 81, head + 82
    k = head + 150                                        # 0-based: file line k + 1
    cells = text[k].split(",")
    if case == "not_a_number":
        cells[4] = "1.2.3"
    elif case == "short_row":
        cells = cells[:4]
    elif case == "nan_time":
        cells[0] = "nan"
    else:
        cells[0] = "0.5"  # back from ~2.9 s
    text[k] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(text) + "\n")
    monkeypatch.setenv("STRAPDOWN_CSV_CHUNK", "64")
    found = []
    for cmd in (["estimate", str(bad), "-o", str(tmp_path / "e.csv")],
                ["allan", str(bad), "--no-progress", "-o", str(tmp_path / "a.json")]):
        code, err = main(cmd), capsys.readouterr().err
        assert_one_line_error(code, err, cmd[0])
        found.append(err)
    with pytest.raises(InputError) as e:
        sio.load(bad)
    found.append(str(e.value))
    at = [int(re.search(r"\blines? (\d+)", m).group(1)) for m in found]
    assert at == [k + 1] * 3, found
