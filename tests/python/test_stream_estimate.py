"""`strapdown estimate` on a CSV log in chunks (small ones forced through
STRAPDOWN_CSV_CHUNK): the output file is byte for byte the whole-file path's
(io.load + attitude.run + write_estimates) for every filter in both precisions,
the errors are the whole-file reader's word for word, the output appears whole or
not at all, and memory does not grow with the log's length."""
import re
import tracemalloc

import numpy as np
import pytest

from strapdown import attitude, io
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.io.estimates import write_estimates
from strapdown.sensors import simulate

COLS = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z"


def _log(n_seconds=30.0, seed=3, six_axis=False):
    """A hand-held log with what a real one has: no usable accelerometer at the
    start, NaN gyro and magnetometer rows, repeated time stamps (some on chunk
    edges below), a gap. Returns the CSV text (column names only, no '#' header,
    so the reference field comes from the first second)."""
    rec = simulate("random", rate=100.0, duration=n_seconds, seed=seed)
    t, gyr, acc, mag = rec.t.copy(), rec.gyr.copy(), rec.acc.copy(), rec.mag.copy()
    acc[:3] = np.nan
    gyr[500:503] = np.nan
    mag[700:760] = np.nan
    dup = np.arange(211, len(t), 97)           # 211 = 105 + 7 * 15 + 1 ... every 97th row
    t[dup] = t[dup - 1]
    keep = np.ones(len(t), bool)
    keep[1500:1530] = False                     # a 0.3 s gap
    data = np.column_stack([t, gyr, acc, mag])[keep]
    cols = COLS
    if six_axis:
        data, cols = data[:, :7], ",".join(COLS.split(",")[:7])
    return cols + "\n" + "\n".join(",".join(f"{v:.9g}" for v in row) for row in data) + "\n"


def _whole_file(path, out, precision, six_axis):
    """The path that holds the whole log in memory (no chunks, no carried state)."""
    rec = io.load(path, require_mag=False)
    inp, _ = attitude.prepare(rec.gyr, rec.acc, None if six_axis else rec.mag, t=rec.t,
                              precision=precision)
    write_estimates(out, rec.t, attitude.run(inp, None, {"gyro": {"q0": None}}))


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("six_axis", [False, True])
def test_chunks_give_the_whole_file_results_bit_for_bit(tmp_path, monkeypatch, capsys,
                                                        precision, six_axis):
    path = tmp_path / "log.csv"
    path.write_text(_log(six_axis=six_axis))
    ref = tmp_path / "whole.csv"
    _whole_file(path, ref, precision, six_axis)
    lines = None
    for chunk in (7, 1000, 10**7):
        monkeypatch.setenv("STRAPDOWN_CSV_CHUNK", str(chunk))
        out = tmp_path / f"chunk{chunk}.csv"
        assert main(["estimate", str(path), "-o", str(out), "--filter", "all",
                     "--precision", precision]) == 0
        so = capsys.readouterr().out.replace(str(out), "OUT")
        assert out.read_bytes() == ref.read_bytes(), f"chunks of {chunk} rows"
        # the summary (rows, NaN rows, duplicates, gap) and the flag counts too
        assert lines is None or so == lines
        lines = so
    assert ("2970" if six_axis else "66") + " row(s) with NaN kept" in lines
    assert "29 duplicate timestamp(s)" in lines and "longest 310 ms" in lines


def _error(tmp_path, monkeypatch, capsys, text, chunk=5):
    """(CLI exit code, its error line with chunks, the whole-file reader's message)."""
    path = tmp_path / "bad.csv"
    path.write_text(text)
    out = tmp_path / "est.csv"
    out.write_text("previous\n")
    monkeypatch.setenv("STRAPDOWN_CSV_CHUNK", str(chunk))
    code = main(["estimate", str(path), "-o", str(out), "--filter", "all"])
    err = capsys.readouterr().err
    assert out.read_text() == "previous\n"  # untouched: the output appears whole or not at all
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "est.csv"]
    with pytest.raises(InputError) as e:
        io.load(path, require_mag=False)
    return code, err, str(e.value)


def _rows(n, t_of=lambda k: 0.01 * k):
    return [f"{t_of(k):.6g},0.01,0.02,0.03,0.1,0.2,-9.8,20,1,40" for k in range(n)]


@pytest.mark.parametrize("case", ["backwards", "nan_time", "not_a_number", "short_row"])
def test_errors_name_the_same_rows_as_the_whole_file_reader(tmp_path, monkeypatch, capsys, case):
    rows = _rows(400)
    if case == "backwards":   # twice, once across a chunk edge (rows 1-based after the header)
        rows[203] = "1.0" + rows[203][rows[203].index(","):]
        rows[350] = "0.5" + rows[350][rows[350].index(","):]
    elif case == "nan_time":  # counted over the whole file, not up to the first
        for k in (120, 121, 300, 399):
            rows[k] = "nan" + rows[k][rows[k].index(","):]
    elif case == "not_a_number":
        rows[333] = rows[333].replace("-9.8", "-9.8x")
    else:
        rows[250] = ",".join(rows[250].split(",")[:5])
    # a header line, then a comment and a blank line inside the data (across chunk edges)
    text = "# frame: ned\n" + COLS + "\n" + "\n".join(rows[:150]) + "\n# a note\n\n" + \
        "\n".join(rows[150:]) + "\n"
    code, err, whole = _error(tmp_path, monkeypatch, capsys, text)
    assert code == 2 and err.count("\n") == 1
    assert whole in err, (whole, err)
    # every message names file lines, as an editor shows them: data row k (0-based) is on
    # line k + 3 before the note, k + 5 after it (counting data rows instead gives other
    # numbers: the mutant fails here)
    where = {"backwards": "at line 208 ", "nan_time": "4 row(s) with no valid time (lines 123, 124, 305, "
             "404)", "not_a_number": "line 338, column 7", "short_row": "line 255 has 5 fields"}[case]
    assert where in err
    lines = text.splitlines()
    n = int(re.search(r"lines? (\d+)", err).group(1))
    assert lines[n - 1] in (rows[203], rows[120], rows[333], rows[250])  # the line shown is that row


def test_a_truncated_last_row_is_dropped_with_the_same_warning(tmp_path, monkeypatch, capsys):
    text = COLS + "\n" + "\n".join(_rows(300)) + "\n0.5,0.01,0.02\n"
    path = tmp_path / "log.csv"
    path.write_text(text)
    monkeypatch.setenv("STRAPDOWN_CSV_CHUNK", "7")
    assert main(["estimate", str(path), "-o", str(tmp_path / "o.csv"), "--filter", "triad"]) == 0
    so = capsys.readouterr().out
    assert "warning: the last row (line 302) is truncated and was dropped" in so
    assert "300 samples" in so
    assert io.load(path).meta["warnings"][0] == "the last row (line 302) is truncated and was dropped"


def _peak(path, out, chunk, monkeypatch, capsys):
    monkeypatch.setenv("STRAPDOWN_CSV_CHUNK", str(chunk))
    tracemalloc.start()
    try:
        assert main(["estimate", str(path), "-o", str(out), "--filter", "triad"]) == 0
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        capsys.readouterr()


def test_memory_does_not_grow_with_the_length(tmp_path, monkeypatch, capsys):
    # 10,000 vs 50,000 rows in chunks of 1,000: the same peak within a little (the
    # whole-file path's grows 5x)
    head = COLS + "\n"
    short, long_ = tmp_path / "short.csv", tmp_path / "long.csv"
    short.write_text(head + "\n".join(_rows(10_000)) + "\n")
    long_.write_text(head + "\n".join(_rows(50_000)) + "\n")
    _peak(short, tmp_path / "a.csv", 1000, monkeypatch, capsys)  # (imports out of the way)
    p_short = _peak(short, tmp_path / "a.csv", 1000, monkeypatch, capsys)
    p_long = _peak(long_, tmp_path / "b.csv", 1000, monkeypatch, capsys)
    assert p_long < 1.5 * p_short, (p_short, p_long)


def test_chunk_size_setting_is_checked(tmp_path, monkeypatch, capsys):
    path = tmp_path / "log.csv"
    path.write_text(COLS + "\n" + "\n".join(_rows(10)) + "\n")
    monkeypatch.setenv("STRAPDOWN_CSV_CHUNK", "0")
    assert main(["estimate", str(path), "-o", str(tmp_path / "o.csv")]) == 2
    assert "STRAPDOWN_CSV_CHUNK must be a positive number of rows" in capsys.readouterr().err


def test_state_blob_of_another_filter_is_refused():
    c = attitude.core.core("float64")
    t = np.arange(5) * 0.01
    z = np.zeros((5, 3))
    acc = np.tile([0.0, 0, -9.8], (5, 1))
    mag = np.tile([20.0, 0, 40], (5, 1))
    *_, blob = c.mekf(t, z, acc, mag, np.array([20.0, 0, 40]), -1, {}, return_state=True)
    with pytest.raises(ValueError, match="ekf: state has .* bytes, expected"):
        c.kf(4, t, z, acc, mag, np.array([0.0, 0, -1]), np.array([20.0, 0, 40]), 0,
             np.full(3, 1e-3), np.zeros(3), np.full(4, 1e-2), 1.0, 1e-4, 0.0, dt0=0.01,
             state=blob)


def test_a_magnetometer_that_starts_late_is_not_a_6d_log(tmp_path, monkeypatch, capsys):
    # no field in the first block (the first 2 s): whether the log is 6D is still the
    # whole log's answer (decided on the first block instead: tried, the outputs differ)
    rows = [r.split(",") for r in _log().splitlines()[1:]]
    for r in rows[:200]:
        r[7:10] = ["nan"] * 3
    path = tmp_path / "late.csv"
    path.write_text(COLS + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    ref_field = ["18", "0", "-14"]
    rec = io.load(path)
    inp, _ = attitude.prepare(rec.gyr, rec.acc, rec.mag, t=rec.t, mag_ref=[18.0, 0, -14])
    whole = tmp_path / "whole.csv"
    write_estimates(whole, rec.t, attitude.run(inp, None, {"gyro": {"q0": None}}))
    monkeypatch.setenv("STRAPDOWN_CSV_CHUNK", "50")
    out = tmp_path / "out.csv"
    assert main(["estimate", str(path), "-o", str(out), "--filter", "all", "--mag-ref",
                 *ref_field]) == 0
    assert out.read_bytes() == whole.read_bytes()
    # without a reference the first second has no field to take the dip from: the
    # whole-file run's error, not a silent 6D run
    capsys.readouterr()
    assert main(["estimate", str(path), "-o", str(out)]) == 2
    assert "no finite accelerometer/magnetometer sample in the first second" in capsys.readouterr().err
