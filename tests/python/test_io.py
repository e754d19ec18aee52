"""Readers: real files (BROAD, x-io), the canonical CSV, and every bad-input rule."""
import math

import h5py
import numpy as np
import pytest

import strapdown.io as sio
from strapdown.errors import InputError
from strapdown.recording import Recording, write_csv


def _rec(n=200, rate=100.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    return Recording(t, rng.normal(0, 0.1, (n, 3)), rng.normal([0, 0, -9.81], 0.1, (n, 3)),
                     rng.normal([20, 0, 40], 0.5, (n, 3)))


def _write(tmp_path, text, name="x.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---- real files ----------------------------------------------------------------------------

def test_broad_mat(broad_dir):
    rec = sio.load(broad_dir / "01_undisturbed_slow_rotation_A.mat")
    assert rec.frame == "enu" and rec.gyr.shape == (len(rec), 3)
    assert rec.rate == pytest.approx(285.714, rel=1e-4)
    assert rec.q_ref.shape == (len(rec), 4) and rec.movement.dtype == bool
    assert 0.2 < rec.movement.mean() < 1.0
    # at rest at the start the accelerometer reads +g along ENU up (after rotation by q_ref)
    assert np.linalg.norm(rec.acc[:100].mean(0)) == pytest.approx(9.81, abs=0.1)
    assert np.linalg.norm(rec.mag[:100].mean(0)) == pytest.approx(49, abs=10)  # Berlin ~50 uT
    assert rec.meta["gaps"]["count"] == 0


def test_broad_hdf5_same_as_mat(broad_dir, tmp_path):
    import scipy.io
    src = broad_dir / "10_undisturbed_slow_translation_A.mat"
    d = scipy.io.loadmat(src)
    p = tmp_path / "trial.hdf5"
    with h5py.File(p, "w") as f:
        for k in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement", "sampling_rate"):
            f[k] = d[k].T if k == "imu_gyr" else d[k]  # one transposed: column-major writers
    a, b = sio.load(src), sio.load(p)
    assert b.meta["format"] == "broad-hdf5"
    np.testing.assert_array_equal(a.gyr, b.gyr)
    np.testing.assert_array_equal(a.q_ref, b.q_ref)
    np.testing.assert_array_equal(a.movement, b.movement)


def test_xio_csv_units_from_header(xio_csv):
    rec = sio.load(xio_csv)
    assert rec.meta["units"] == {"t": "s", "gyr": "deg/s", "acc": "g", "mag": "uT"}
    assert rec.rate == pytest.approx(99.2, abs=0.5)
    # the log starts at rest: |acc| = 1 g in m/s^2, gyro near zero in rad/s
    assert np.linalg.norm(rec.acc[:50], axis=1).mean() == pytest.approx(9.80665, rel=0.02)
    assert np.abs(rec.gyr[:50]).max() < math.radians(2)
    assert rec.meta["mag_repeat_fraction"] > 0.5  # magnetometer slower than the IMU
    assert rec.meta["gaps"]["count"] > 0 and rec.meta["gaps"]["max_dt_s"] < 0.05
    assert "gap" in sio.summary(rec)


# ---- canonical CSV -------------------------------------------------------------------------

def test_canonical_roundtrip_with_truth_and_extra(tmp_path):
    rec = _rec()
    rec.q_ref = np.tile([1.0, 0, 0, 0], (len(rec), 1))
    write_csv(rec, tmp_path / "c.csv", extra={"note": np.zeros(len(rec))})
    back = sio.load(tmp_path / "c.csv")
    np.testing.assert_allclose(back.gyr, rec.gyr, rtol=1e-9)
    np.testing.assert_allclose(back.mag, rec.mag, rtol=1e-9)
    np.testing.assert_allclose(back.q_ref, rec.q_ref)
    assert back.meta["units"]["gyr"] == "rad/s" and back.frame == "ned"


def test_headerless_and_comments_and_frame(tmp_path):
    rec = _rec(20)
    rows = np.column_stack([rec.t, rec.gyr, rec.acc, rec.mag])
    text = "# strapdown record\n# frame: enu\n" + "\n".join(" ".join(f"{v:.9g}" for v in r) for r in rows)
    back = sio.load(_write(tmp_path, text))
    np.testing.assert_allclose(back.acc, rec.acc, rtol=1e-8)
    assert back.frame == "enu" and back.meta["header"]["frame"] == "enu"


def test_columns_map_units_and_semicolons(tmp_path):
    text = "stamp;wx;wy;wz;ax;ay;az;bx;by;bz;status\n" + "".join(
        f"{i * 10};90;0;0;0;0;1;50000;0;0;ok\n" for i in range(10))
    p = _write(tmp_path, text)
    rec = sio.load(p, columns="t=stamp", gyr_unit="deg/s", acc_unit="g", mag_unit="nT", t_unit="ms")
    assert rec.t[1] == pytest.approx(0.01)
    assert rec.gyr[0, 0] == pytest.approx(math.pi / 2)
    assert rec.acc[0, 2] == pytest.approx(9.80665)
    assert rec.mag[0, 0] == pytest.approx(50.0)
    # the same by position (0-based indices, canonical order)
    rec2 = sio.load(p, columns=",".join(str(i) for i in range(10)), gyr_unit="deg/s", acc_unit="g",
                    mag_unit="nT", t_unit="ms")
    np.testing.assert_array_equal(rec.gyr, rec2.gyr)


def test_option_overrides_header_unit(tmp_path):
    text = "t,gx (deg/s),gy (deg/s),gz (deg/s),ax,ay,az,mx,my,mz\n0,1,2,3,0,0,9.8,1,2,3\n0.01,1,2,3,0,0,9.8,1,2,3\n"
    assert sio.load(_write(tmp_path, text)).gyr[0, 0] == pytest.approx(math.radians(1))
    assert sio.load(_write(tmp_path, text), gyr_unit="rad/s").gyr[0, 0] == 1.0


def test_rate_instead_of_time(tmp_path):
    text = "gx,gy,gz,ax,ay,az,mx,my,mz\n" + "0,0,0,0,0,9.8,1,2,3\n" * 5
    rec = sio.load(_write(tmp_path, text), rate=50)
    np.testing.assert_allclose(rec.t, np.arange(5) / 50)


def test_nan_sensor_rows_kept_and_counted(tmp_path):
    text = ("t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"
            "0,0,0,0,0,0,9.8,1,2,3\n0.01,,0,0,0,0,9.8,1,2,3\n0.02,0,0,0,0,0,9.8,nan,NaN,\n"
            "0.03,0,0,0,0,0,9.8,1,2,3\n")
    rec = sio.load(_write(tmp_path, text))
    assert len(rec) == 4
    assert rec.meta["nan_rows"] == {"gyr": 1, "acc": 0, "mag": 1, "any": 2}
    assert rec.meta["nan_row_index"] == [1, 2]


def test_gaps_detected_non_uniform_ok(tmp_path):
    rec = _rec(100)
    t = rec.t.copy()
    t += np.random.default_rng(1).uniform(-1e-3, 1e-3, len(t)) * (np.arange(len(t)) > 0)
    t[60:] += 0.05  # a 50 ms hole
    rec.t = np.sort(t)
    write_csv(rec, tmp_path / "g.csv")
    g = sio.load(tmp_path / "g.csv").meta["gaps"]
    assert g["count"] == 1 and g["rows"] == [61]
    assert g["max_dt_s"] == pytest.approx(0.06, abs=0.003)


# ---- bad input: one clear InputError -------------------------------------------------------

HDR = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"


@pytest.mark.parametrize("text, match", [
    ("", "empty file"),
    (HDR, "no data rows"),
    ("t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0,0,0,0,0,0,9.8\n", r"missing column\(s\) mag_x, mag_y, mag_z"),
    ("time,a,b,c\n0,1,2,3\n", "missing column"),
    (HDR + "0,0,0,0,0,0,9.8,1,2,3\nnan,0,0,0,0,0,9.8,1,2,3\n,0,0,0,0,0,9.8,1,2,3\n0.3,0,0,0,0,0,9.8,1,2,3\n",
     r"2 row\(s\) with no valid time \(lines 3, 4\)"),
    (HDR + "0,0,0,0,0,0,9.8,1,2,3\n0.2,0,0,0,0,0,9.8,1,2,3\n0.1,0,0,0,0,0,9.8,1,2,3\n",
     "time goes backwards at line 4 "),
    (HDR + "0,nan,nan,nan,nan,nan,nan,nan,nan,nan\n0.1,,,,,,,,,\n", "no row with finite"),
    (HDR + "0,0,0,0,0,0,9.8,1,2,3\n0.1,0,zero,0,0,0,9.8,1,2,3\n", r"line 3, column 3: not a number: 'zero'"),
    (HDR + "0,0,0,0,0,0,9.8,1,2,3\n0.1,0,0\n0.2,0,0,0,0,0,9.8,1,2,3\n", "line 3 has 3 fields"),
    ("1,2,3\n4,5,6\n", "no header and 3 columns"),
])
def test_bad_csv(tmp_path, text, match):
    with pytest.raises(InputError, match=match) as e:
        sio.load(_write(tmp_path, text))
    assert "\n" not in str(e.value)


def test_arrays_without_lines_name_samples():
    # data that have no file lines (.mat, bags, arrays) are named by 0-based sample index
    from strapdown.io._checks import finish
    t = np.arange(8) * 0.01
    z = np.zeros((8, 3)) + [0, 0, 9.8]
    bad = t.copy()
    bad[[2, 5]] = np.nan
    with pytest.raises(InputError, match=r"2 row\(s\) with no valid time \(samples 2, 5\)"):
        finish(bad, z, z, z, source="a.mat")
    back = t.copy()
    back[6] = 0.0
    with pytest.raises(InputError, match="time goes backwards at sample 6 "):
        finish(back, z, z, z, source="a.mat")
    with pytest.raises(InputError, match="time goes backwards at line 17 "):  # a CSV's lines
        finish(back, z, z, z, source="a.csv", lines=np.arange(11, 19))


def test_truncated_last_row_dropped_with_warning(tmp_path):
    rec = sio.load(_write(tmp_path, HDR + "0,0,0,0,0,0,9.8,1,2,3\n0.1,0,0,0,0,0,9.8,1,2,3\n0.2,0,0,0"))
    assert len(rec) == 2 and "truncated" in rec.meta["warnings"][0]


def test_bad_paths_and_types(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        sio.load(tmp_path / "nope.csv")
    with pytest.raises(InputError, match="unknown file type '.xyz'"):
        sio.load(_write(tmp_path, "x", "a.xyz"))
    with pytest.raises(InputError, match="not a ROS 2 bag"):
        sio.load(tmp_path)
    with pytest.raises(InputError, match="not a readable .mat"):
        sio.load(_write(tmp_path, "garbage", "t.mat"))
    with pytest.raises(InputError, match="unknown gyr unit"):
        sio.load(_write(tmp_path, HDR + "0,0,0,0,0,0,9.8,1,2,3\n"), gyr_unit="rpm")
    with pytest.raises(InputError, match="unknown column 'gyro_x'"):
        sio.load(_write(tmp_path, HDR + "0,0,0,0,0,0,9.8,1,2,3\n"), columns="gyro_x=1")


def test_broad_missing_variable(tmp_path):
    p = tmp_path / "t.hdf5"
    with h5py.File(p, "w") as f:
        f["imu_gyr"] = np.zeros((5, 3))
    with pytest.raises(InputError, match=r"missing variable\(s\) imu_acc, imu_mag"):
        sio.load(p)


def test_cli_options_roundtrip(tmp_path):
    import argparse
    ap = argparse.ArgumentParser()
    ap.add_argument("input")
    from strapdown.cli.inputs import add_input_options, load_from_args
    add_input_options(ap)
    p = _write(tmp_path, "t,gx,gy,gz,ax,ay,az,mx,my,mz\n0,180,0,0,0,0,1,1,2,3\n0.01,180,0,0,0,0,1,1,2,3\n")
    args = ap.parse_args([str(p), "--gyr-unit", "deg/s", "--acc-unit", "g"])
    rec = load_from_args(args)
    np.testing.assert_array_equal(load_from_args(args.input, args).gyr, rec.gyr)
    assert rec.gyr[0, 0] == pytest.approx(math.pi) and rec.acc[0, 2] == pytest.approx(9.80665)
    with pytest.raises(SystemExit):
        ap.parse_args([str(p), "--acc-unit", "furlongs"])


def test_unit_hint_warning(tmp_path):
    rec = sio.load(_write(tmp_path, HDR + "0,0,0,0,0,0,1,20,0,40\n0.01,0,0,0,0,0,1,20,0,40\n"))
    assert any("pass acc_unit=g" in w for w in rec.meta["warnings"])


def test_recorder_log(tmp_path):
    # the recorder's own CSV (strapdown.io.serial_protocol.LogWriter): canonical columns, the
    # on-board estimate as <mode>_q_*, then frame metadata; a magnetometer error row is NaN
    from strapdown.io.serial_protocol import LogWriter
    p = tmp_path / "rec.csv"
    with open(p, "w") as fh:
        w = LogWriter(fh)
        for i in range(20):
            mag = [np.nan] * 3 if i == 7 else [20.0, 1.0, 40.0]
            w.write({"t": i * 0.025, "gyr": [0.01, 0, 0], "acc": [0, 0, -9.8], "mag": mag, "seq": i,
                     "status": 0, "missed": 0, "q": [1.0, 0, 0, 0], "mode": "ekf", "flags": 0,
                     "busy_us": 900})
    rec = sio.load(p)
    assert len(rec) == 20 and rec.q_ref is None  # the on-board estimate is not a reference
    assert rec.meta["nan_rows"]["mag"] == 1 and rec.rate == pytest.approx(40.0)


def test_estimate_reads_xio_without_flags(xio_csv, tmp_path):
    from strapdown.cli.main import main
    out = tmp_path / "out.csv"
    assert main(["estimate", str(xio_csv), "-o", str(out), "--filter", "ekf"]) == 0
    rows = out.read_text().splitlines()
    assert len(rows) == 13514 + 1 and rows[0].startswith("t,ekf_q_w")


# ---- never a traceback: any text is either read or refused with InputError -------------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.sampled_from(
    ["", "nan", "x", "1e400", "-", " 3 ", "0x10", "1,5"]), st.integers(-10**6, 10**6).map(str))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.sampled_from([HDR.strip(), "t;gx;gy;gz;ax;ay;az;mx;my;mz", "", "a,b,c"]),
       rows=st.lists(st.lists(_cells, min_size=0, max_size=12), max_size=8),
       junk=st.text(max_size=40))
def test_fuzz_csv_reads_or_refuses(tmp_path, header, rows, junk):
    delim = ";" if ";" in header else ","
    text = "\n".join([header] + [delim.join(r) for r in rows] + [junk])
    p = tmp_path / "fuzz.csv"
    p.write_text(text)
    try:
        rec = sio.load(p)
    except InputError as e:
        assert "\n" not in str(e)
        return
    assert len(rec) >= 1 and np.isfinite(rec.t).all() and (np.diff(rec.t) >= 0).all()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(3, 60), nan_rows=st.sets(st.integers(0, 59), max_size=10), seed=st.integers(0, 99))
def test_nan_rows_counted_exactly(tmp_path, n, nan_rows, seed):
    rec = _rec(n, seed=seed)
    bad = sorted(i for i in nan_rows if i < n)
    if len(bad) == n:
        return
    rec.gyr[bad, seed % 3] = np.nan
    write_csv(rec, tmp_path / "n.csv")
    back = sio.load(tmp_path / "n.csv")
    assert back.meta["nan_rows"]["gyr"] == len(bad) == back.meta["nan_rows"]["any"]
    assert back.meta.get("nan_row_index", []) == bad[:20]


def test_infinite_readings_become_nan(tmp_path):
    rec = sio.load(_write(tmp_path, HDR + "0,0,0,0,0,0,9.8,1,2,3\n0.01,inf,0,0,0,0,9.8,1,2,-1e400\n"))
    assert np.isnan(rec.gyr[1, 0]) and np.isnan(rec.mag[1, 2]) and rec.meta["nan_rows"]["any"] == 1


def test_plausibility_gyro_in_deg_s_and_time_in_ms(tmp_path, capsys):
    # a gyro in deg/s declared (or defaulted) as rad/s, and time in ms read as s:
    # each gets one line naming the flag that fixes it; right units get none
    import numpy as np
    from strapdown.recording import Recording, write_csv
    from strapdown.sensors import simulate
    rec = simulate("random", rate=100.0, duration=60.0, seed=2)
    good = tmp_path / "good.csv"
    write_csv(rec, good)
    assert not [w for w in sio.load(good).meta["warnings"] if "gyroscope turns" in w]
    deg = tmp_path / "deg.csv"
    write_csv(Recording(rec.t, np.degrees(rec.gyr), rec.acc, rec.mag), deg)
    w = [w for w in sio.load(deg).meta["warnings"] if "gyroscope turns" in w]
    assert len(w) == 1 and "pass gyr_unit=deg/s" in w[0]
    assert not [w for w in sio.load(deg, gyr_unit="deg/s").meta["warnings"] if "gyroscope turns" in w]
    ms = tmp_path / "ms.csv"
    write_csv(Recording(rec.t * 1000.0, rec.gyr, rec.acc, rec.mag), ms)
    w = [w for w in sio.load(ms).meta["warnings"] if "time step" in w]
    assert len(w) == 1 and "pass t_unit=ms" in w[0] and "(0.1 Hz)" in w[0]
    assert not [w for w in sio.load(ms).meta["warnings"] if "gyroscope turns" in w]
    assert not [w for w in sio.load(ms, t_unit="ms").meta["warnings"] if "time step" in w]


def test_load_refuses_keywords_it_would_ignore(tmp_path, broad_dir, xio_csv):
    """A misspelled keyword, or one of another format, is an error naming it (never read
    with the default silently); a rate for a CSV that has time stamps too."""
    import strapdown.io as sio
    mat = broad_dir / "01_undisturbed_slow_rotation_A.mat"
    with pytest.raises(InputError, match=r"unknown keyword gyro_unit \(valid: .*gyr_unit"):
        sio.load(xio_csv, gyro_unit="deg/s")
    with pytest.raises(InputError, match="topic applies to ROS bags only"):
        sio.load(xio_csv, topic="/imu")
    with pytest.raises(InputError, match="rate applies to CSV files without a time column only"):
        sio.load(mat, rate=100)
    with pytest.raises(InputError, match="frame applies to CSV files"):
        sio.load(mat, frame="ned")
    with pytest.raises(InputError, match="has a time column .*rate is for a log without one: drop rate"):
        sio.load(xio_csv, rate=100)
    assert len(sio.load(mat, gyr_unit="rad/s", require_mag=True)) > 0  # its own keywords


def test_estimate_refuses_t_and_rate_together():
    import strapdown
    n = 50
    with pytest.raises(InputError, match="give t or rate, not both"):
        strapdown.estimate(np.zeros((n, 3)), np.tile([0, 0, -9.81], (n, 1)), t=np.arange(n) / 50.0,
                           rate=100.0)
