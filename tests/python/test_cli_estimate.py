"""`strapdown estimate` end to end, and its bad-input contract: one line, exit 2."""
import subprocess
import sys

import numpy as np
import pytest

from strapdown.recording import write_csv
from strapdown.sensors import simulate


def cli(*args):
    p = subprocess.run([sys.executable, "-m", "strapdown.cli.main", *map(str, args)],
                       capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    rec = simulate("paper", rate=40, seed=1)
    path = d / "sim.csv"
    write_csv(rec, path)
    return path, rec


def test_estimate_default_is_the_recommended_filter(sim_csv, tmp_path):
    path, rec = sim_csv
    out = tmp_path / "out.csv"
    code, so, se = cli("estimate", path, "-o", out, "--mag-ref", *rec.meta["mag_ref_ned"])
    assert code == 0, se
    header = out.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "mekf_q_w"] and not any(c.startswith("ekf") for c in header)


def test_estimate_writes_every_filter(sim_csv, tmp_path):
    path, rec = sim_csv
    out, fig = tmp_path / "out.csv", tmp_path / "fig.png"
    code, so, se = cli("estimate", path, "-o", out, "--plot", fig, "--filter", "all", "--mag-ref",
                       *rec.meta["mag_ref_ned"])
    assert code == 0, se
    header = out.read_text().splitlines()[0].split(",")
    for f in ("triad", "gyro", "ekf", "ekf_rw"):
        for c in ("q_w", "q_x", "q_y", "q_z", "roll", "pitch", "yaw"):
            assert f"{f}_{c}" in header
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[0] == len(rec)  # one row per input row
    assert fig.stat().st_size > 10_000


def test_estimate_one_filter_float32_enu(sim_csv, tmp_path):
    path, _ = sim_csv
    out = tmp_path / "o.csv"
    code, _, se = cli("estimate", path, "-o", out, "--filter", "ekf", "--filter", "triad",
                      "--precision", "float32", "--frame", "enu")
    assert code == 0, se
    header = out.read_text().splitlines()[0]
    assert header.startswith("t,ekf_q_w") and "triad_yaw" in header and "ekf_rw" not in header


def test_estimate_broad_trial(broad_dir, tmp_path):
    trial = sorted(broad_dir.glob("*.mat"))[0]
    out = tmp_path / "b.csv"
    code, so, se = cli("estimate", trial, "-o", out, "--filter", "ekf")
    assert code == 0, se
    assert "ENU" in so


def test_estimate_xio_log(xio_csv, tmp_path):
    out = tmp_path / "x.csv"
    code, so, se = cli("estimate", xio_csv, "-o", out, "--filter", "ekf_rw")
    assert code == 0, se


def _bad(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


HEAD = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"
ROW = "{t},0,0,0,0,0,-9.81,20,0,30\n"


@pytest.mark.parametrize("name, text", [
    ("missing.csv", "t,gyr_x,gyr_y,gyr_z\n0,0,0,0\n"),
    ("empty.csv", ""),
    ("header_only.csv", HEAD),
    ("backwards.csv", HEAD + ROW.format(t=0) + ROW.format(t=0.2) + ROW.format(t=0.1)),
    ("nan_time.csv", HEAD + ROW.format(t=0) + ROW.format(t="nan") + ROW.format(t=0.2)),
    ("all_nan.csv", HEAD + "0,nan,nan,nan,nan,nan,nan,nan,nan,nan\n"),
    ("garbage.csv", "\x00\x01\x02 not a csv at all"),
    ("unknown.xyz", "whatever"),
])
def test_bad_input_one_line_exit_2(tmp_path, name, text):
    path = _bad(tmp_path, name, text)
    code, so, se = cli("estimate", path, "-o", tmp_path / "o.csv")
    assert code == 2, (code, se)
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in se, se
    assert lines[0].startswith("strapdown estimate: error:")


def test_missing_file_exit_2(tmp_path):
    code, _, se = cli("estimate", tmp_path / "nope.csv", "-o", tmp_path / "o.csv")
    assert code == 2 and len(se.strip().splitlines()) == 1, se


def test_nan_sensor_rows_are_kept_and_counted(tmp_path):
    rows = [ROW.format(t=k * 0.02) for k in range(100)]
    rows[50] = f"{50 * 0.02},nan,0,0,0,0,-9.81,20,0,30\n"
    path = _bad(tmp_path, "nanrow.csv", HEAD + "".join(rows))
    out = tmp_path / "o.csv"
    code, so, se = cli("estimate", path, "-o", out, "--filter", "ekf")
    assert code == 0, se
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[0] == 100 and np.all(np.isfinite(data))


def test_gyro_from_zero_as_in_fig3(sim_csv, tmp_path):
    path, _ = sim_csv
    out = tmp_path / "g.csv"
    code, _, se = cli("estimate", path, "-o", out, "--filter", "gyro", "--gyro-start", "zero")
    assert code == 0, se
    first = np.loadtxt(out, delimiter=",", skiprows=1)[0]
    assert np.allclose(first[1:5], [1, 0, 0, 0])


def test_estimate_six_axis_log(sim_csv, tmp_path):
    """A log without magnetometer columns: accepted, said to be 6-axis, every
    filter that can run without the field gives a finite tilt with yaw 0 at
    the start."""
    path, rec = sim_csv
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith('#')]
    cols = lines[0].split(",")
    keep = [i for i, c in enumerate(cols) if not c.startswith("mag_")]
    six = tmp_path / "six.csv"
    six.write_text("\n".join(",".join(r.split(",")[i] for i in keep) for r in lines) + "\n")
    out = tmp_path / "o.csv"
    code, so, se = cli("estimate", six, "-o", out, *sum((["--filter", f] for f in
                                                          ("triad", "gyro", "ekf", "ekf_rw")), []))
    assert code == 0, se
    assert "no magnetometer" in so and "heading from the gyro only" in so
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.isfinite(data).all() and data.shape[0] == len(rec)
    header = out.read_text().splitlines()[0].split(",")
    for f in ("triad", "gyro", "ekf", "ekf_rw"):
        assert abs(data[0, header.index(f"{f}_yaw")]) < 1e-6
