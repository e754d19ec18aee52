"""Allan deviation engine: equality with allantools.oadev, streaming, sources, bad input."""
import subprocess
import sys

import allantools
import numpy as np
import pytest

from strapdown.analysis.allan import (AllanStream, allan_deviation, confidence, edf_simple, plan,
                                      tau_grid)
from strapdown.analysis.streams import allan_from_source, open_source
from strapdown.cli.main import main
from strapdown.errors import InputError
from strapdown.recording import Recording, write_csv

FS = 50.0


def noisy(n, c=3, seed=0):
    """White + random walk + large offsets (acc_z-like): a hard case for the sums."""
    rng = np.random.default_rng(seed)
    y = rng.standard_normal((n, c)) * 1e-3 + np.linspace(-10, 10, c)
    y += np.cumsum(rng.standard_normal((n, c)) * 1e-6, axis=0)
    return y


@pytest.mark.parametrize("taus", ["octave", 20, "explicit"])
def test_equals_allantools(taus):
    y = noisy(60000)
    grid = np.array([0.02, 0.1, 0.5, 3.3, 47.0, 400.0]) if taus == "explicit" else taus
    r = allan_deviation(y, FS, taus=grid)
    assert r.adev.shape == (len(r.tau), 3) and r.clusters.shape == r.tau.shape
    assert np.all(r.stride == 1)
    for c in range(3):
        t, a, _, n = allantools.oadev(y[:, c], rate=FS, data_type="freq", taus=r.tau)
        np.testing.assert_array_equal(np.round(t * FS), r.clusters)
        np.testing.assert_array_equal(n, r.count)
        np.testing.assert_allclose(r.adev[:, c], a, rtol=1e-9, atol=0)


def test_one_dimensional_and_grid():
    y = noisy(10000, 1)[:, 0]
    r = allan_deviation(y, FS)
    assert r.adev.shape[1] == 1
    np.testing.assert_array_equal(r.clusters, 2 ** np.arange(len(r.tau)))
    assert 2 * r.clusters[-1] + 1 <= 10000
    r2 = allan_deviation(y, FS, max_tau=10.0)
    assert r2.tau[-1] == 256 / FS  # 512 / 50 = 10.24 s > max_tau
    np.testing.assert_allclose(r2.adev, r.adev[:len(r2.tau)], rtol=1e-12)
    m = tau_grid(10000, FS, 10)
    assert m[0] == 1 and np.all(np.diff(m) > 0)


def test_chunked_stream_equals_one_shot():
    y = noisy(30000)
    ref = allan_deviation(y, FS)
    s = AllanStream(3, FS, n=len(y))
    rng = np.random.default_rng(1)
    i = 0
    while i < len(y):
        k = int(rng.integers(1, 5000))
        s.push(y[i:i + k])
        i += k
        s.result() if i > 10 else None  # reading mid-stream leaves the state alone
    r = s.result()
    np.testing.assert_allclose(r.adev, ref.adev, rtol=1e-12)
    np.testing.assert_array_equal(r.count, ref.count)


def test_threads_same_result():
    y = noisy(20000, 6)
    a = allan_deviation(y, FS, threads=1)
    b = allan_deviation(y, FS, threads=3)
    np.testing.assert_allclose(a.adev, b.adev, rtol=1e-13)


def test_memory_bounded_long_clusters():
    # a tiny budget forces block-stride clusters: memory stays within it
    y = noisy(200000, 2)
    r = allan_deviation(y, FS, memory=2**20)
    assert np.any(r.stride > 1) and np.all(r.clusters[r.stride > 1] % r.stride[r.stride > 1] == 0)
    full = allan_deviation(y, FS)
    fine = r.stride == 1
    np.testing.assert_allclose(r.adev[fine], full.adev[: fine.sum()], rtol=1e-12)
    s = AllanStream(6, 1000.0, max_tau=36 * 3600.0, memory=160 * 2**20)  # 100 h-class stream
    assert s.mem_bytes <= 160 * 2**20
    m, fine_max = plan(6, 2 ** np.arange(28), 160 * 2**20)
    assert fine_max > 10**5 and np.all(np.diff(m) > 0)


def test_confidence_matches_allantools():
    for m, alpha in [(1, 0), (16, 0), (64, -1), (8, -2), (4, 2), (32, 1)]:
        assert edf_simple(10001, m, alpha) == pytest.approx(allantools.edf_simple(10001, m, alpha),
                                                            rel=1e-12)
    lo, hi = confidence(2.0, 50.0)
    alo, ahi = allantools.confidence_interval(2.0, 50.0)
    assert lo == pytest.approx(alo) and hi == pytest.approx(ahi)
    r = allan_deviation(noisy(5000), FS)
    assert np.all(r.lo < r.adev) and np.all(r.adev < r.hi)
    # intervals widen with tau (fewer independent clusters)
    assert np.all(np.diff((r.hi - r.lo)[:, 0] / r.adev[:, 0]) > 0)


def test_raw_i16_exact_and_scaled(tmp_path):
    rng = np.random.default_rng(3)
    counts = (rng.standard_normal((40000, 3)) * 300 + [1000, -2000, 30000]).astype("<i2")
    p = tmp_path / "log.i16"
    counts.tofile(p)
    src = open_source(p, fmt="i16le", channels=3, rate=FS, scale="0.5")
    r, warn = allan_from_source(src, progress=False)
    ref = allan_deviation(counts.astype(float), FS)
    np.testing.assert_allclose(r.adev, 0.5 * ref.adev, rtol=1e-12)
    assert warn == [] and r.columns == ["gyr_x", "gyr_y", "gyr_z"]
    (tmp_path / "bad.i16").write_bytes(b"\x00" * 7)
    with pytest.raises(InputError, match="whole number"):
        open_source(tmp_path / "bad.i16", fmt="i16le", channels=3, rate=FS)


def test_raw_f32_stdin_cli(tmp_path):
    y = noisy(20000, 6).astype("<f4")
    out = tmp_path / "n.json"
    proc = subprocess.run([sys.executable, "-m", "strapdown.cli.main", "allan", "-", "--format", "f32le",
                           "--channels", "6", "--rate", "100", "-o", str(out)], input=y.tobytes(),
                          capture_output=True)
    assert proc.returncode == 0, proc.stderr.decode()
    assert b"gyroscope" in proc.stdout and b"accelerometer" in proc.stdout
    from strapdown.analysis.noise import load_noise
    d = load_noise(out)
    assert d["rate"] == 100.0 and "mag" not in d


def test_npy_and_csv_sources(tmp_path):
    y = noisy(12000, 9)
    np.save(tmp_path / "y.npy", y)
    src = open_source(tmp_path / "y.npy", rate=FS)
    assert src.columns[0] == "gyr_x" and src.columns[-1] == "mag_z"
    r, _ = allan_from_source(src.select("acc"), progress=False)
    ref = allan_deviation(y[:, 3:6], FS)
    np.testing.assert_allclose(r.adev, ref.adev, rtol=1e-12)
    t = np.arange(len(y)) / FS
    write_csv(Recording(t, y[:, :3], y[:, 3:6], y[:, 6:]), tmp_path / "y.csv")
    src = open_source(tmp_path / "y.csv", chunk_rows=1000)
    assert src.rate == pytest.approx(FS)
    r, warn = allan_from_source(src, progress=False)
    rows = [ln for ln in (tmp_path / "y.csv").read_text().splitlines() if not ln.startswith("#")]
    ref = allan_deviation(np.loadtxt(rows[1:], delimiter=",")[:, 1:10], FS)  # '# ...' lines, columns
    np.testing.assert_allclose(r.adev, ref.adev, rtol=1e-12)
    assert r.rate == pytest.approx(FS, rel=1e-9) and warn == []


def test_csv_through_the_io_table_reader(tmp_path):
    # the Allan CSV path is io's reader: comment and blank lines inside the data are
    # skipped, a chunk edge changes nothing, a truncated last row is dropped with the
    # estimation reader's warning, and a bad value is named by its file line
    y = noisy(5000, 9)
    t = np.arange(len(y)) / FS
    write_csv(Recording(t, y[:, :3], y[:, 3:6], y[:, 6:]), tmp_path / "y.csv")
    text = (tmp_path / "y.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(text) if not ln.startswith("#"))
    text[head + 2000:head + 2000] = ["# moved the cable", ""]
    (tmp_path / "c.csv").write_text("\n".join(text) + "\n0.5,1,2\n")
    ref = allan_deviation(np.loadtxt(text[head + 1:], delimiter=",")[:, 1:4], FS)  # as written
    for chunk in (777, 1 << 16):
        src = open_source(tmp_path / "c.csv", chunk_rows=chunk).select("gyr")
        r, warn = allan_from_source(src, progress=False)
        np.testing.assert_allclose(r.adev, ref.adev, rtol=1e-12)
        assert warn == [f"the last row (line {len(text) + 1}) is truncated and was dropped"]
    cells = text[head + 3000].split(",")
    cells[2] = ""  # an empty cell is a missing value: refused by the engine, with its line
    text[head + 3000] = ",".join(cells)
    (tmp_path / "e.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(InputError, match=f"non-finite value \\(nan\\) in gyr_y at line {head + 3001}:"):
        allan_from_source(open_source(tmp_path / "e.csv", chunk_rows=777), progress=False)


def test_broad_trial(broad_dir):
    path = sorted(broad_dir.glob("*.mat"))[0]
    r, warn = allan_from_source(open_source(path).select("gyr"), max_tau=10.0, progress=False)
    assert any("moving" in w for w in warn)  # BROAD trials are not static: said so
    assert r.rate == pytest.approx(285.714, rel=1e-4)
    assert r.adev.shape[1] == 3 and np.all(np.isfinite(r.adev)) and np.all(r.adev > 0)


def test_bad_input(tmp_path):
    y = noisy(1000)
    y[500, 1] = np.nan
    with pytest.raises(InputError, match="non-finite.*ch1.*sample 500"):
        allan_deviation(y, FS)
    with pytest.raises(InputError, match="constant"):
        allan_deviation(np.column_stack([noisy(1000, 1)[:, 0], np.full(1000, 3.0)]), FS)
    with pytest.raises(InputError, match="too few samples"):
        allan_deviation(np.ones(2), FS)
    with pytest.raises(InputError, match="too few samples for tau = 100 s"):
        allan_deviation(noisy(1000), FS, taus=[0.1, 100.0])
    with pytest.raises(InputError, match="rate"):
        allan_deviation(noisy(100), 0.0)
    with pytest.raises(InputError, match="unknown tau grid"):
        allan_deviation(noisy(100), FS, taus="weekly")
    with pytest.raises(InputError, match="unknown file type"):
        open_source(tmp_path / "x.xyz") if (tmp_path / "x.xyz").write_text("1") else None
    with pytest.raises(InputError, match="channels=C"):
        open_source("-", fmt="f32le", rate=FS)


def _csv_with_time(path, t):
    y = noisy(len(t), 9)
    write_csv(Recording(t, y[:, :3], y[:, 3:6], y[:, 6:]), path)


def test_time_gaps_and_jitter(tmp_path, capsys):
    t = np.arange(3000) / FS
    t[1500:] += 0.5  # a 0.5 s hole
    _csv_with_time(tmp_path / "gap.csv", t)
    assert main(["allan", str(tmp_path / "gap.csv"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "1 gap(s)" in err and "t = 29.98" in err and len(err.strip().splitlines()) == 1
    text = (tmp_path / "gap.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(text) if not ln.startswith("#"))
    # the line of the row before the gap (sample 1499: data start on line head + 2)
    assert f"at line {head + 1501})" in err and text[head + 1500].startswith("29.98")
    rng = np.random.default_rng(0)
    t = np.arange(3000) / FS + rng.uniform(-0.003, 0.003, 3000)  # 12% RMS of the step, no gap
    _csv_with_time(tmp_path / "jit.csv", t)
    assert main(["allan", str(tmp_path / "jit.csv"), "--no-progress"]) == 2
    assert "jitter" in capsys.readouterr().err
    t = np.arange(3000) / FS + rng.uniform(-0.0006, 0.0006, 3000)
    _csv_with_time(tmp_path / "ok.csv", t)
    assert main(["allan", str(tmp_path / "ok.csv"), "--no-progress"]) == 0
    assert "warning: timing jitter" in capsys.readouterr().err


def test_cli_errors_exit_2(tmp_path, capsys):
    assert main(["allan", str(tmp_path / "missing.csv")]) == 2
    assert main(["allan", "-", "--format", "f99le"]) == 2
    np.save(tmp_path / "c.npy", np.ones((100, 3)))
    assert main(["allan", str(tmp_path / "c.npy"), "--rate", "50"]) == 2
    assert main(["allan", str(tmp_path / "c.npy")]) == 2  # no rate
    np.save(tmp_path / "y.npy", noisy(1000))
    assert main(["allan", str(tmp_path / "y.npy"), "--rate", "50", "--taus", "fast"]) == 2
    assert main(["allan", str(tmp_path / "y.npy"), "--rate", "50", "--max-tau", "soon"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 6 and all(line.startswith("strapdown allan: error:") for line in err)


def test_long_record_with_large_offset_is_exact():
    """2 M samples of 9.81 m/s^2 + 1e-3 noise, on a 2^-20 grid so that an exact
    int64 reference exists: the running sums reach 2e7 while the differences
    are ~1e-3, yet the engine matches to 1e-12 (a plain prefix sum in double
    would lose ~6 digits)."""
    n = 2_000_000
    rng = np.random.default_rng(9)
    k = np.round((9.81 + 1e-3 * rng.standard_normal(n)) * 2**20).astype(np.int64)
    y = k / 2.0**20
    r = allan_deviation(y, FS)
    P = np.concatenate([[0], np.cumsum(k)])
    for t, m in enumerate(r.clusters):
        d = (P[2 * m:] - 2 * P[m:-m] + P[:-2 * m]).astype(float) / 2.0**20
        ref = np.sqrt(np.sum(d * d) / (2.0 * m * m * len(d)))
        assert r.adev[t, 0] == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("threads", [1, 3])
def test_refused_chunk_changes_no_channel(threads):
    # a chunk with one bad value is refused whole, in every channel group:
    # the stream then equals one that never saw it (without the whole-chunk
    # check, threads=3 kept the chunk in the groups without the NaN)
    from strapdown.analysis.allan import AllanStream
    rng = np.random.default_rng(7)
    a, b, bad = rng.standard_normal((3, 20000, 6))
    bad[100, 5] = np.nan
    s = AllanStream(6, FS, max_tau=10.0, threads=threads)
    ref = AllanStream(6, FS, max_tau=10.0, threads=1)
    s.push(a)
    with pytest.raises(InputError, match="ch5 at sample 20100"):
        s.push(bad)
    s.push(b)
    ref.push(a)
    ref.push(b)
    assert s.samples == ref.samples == 40000
    np.testing.assert_array_equal(s.result().adev, ref.result().adev)


def test_transposed_array_refused_before_any_allocation(tmp_path, capsys):
    # (channels, samples) is refused at once (it used 6.4 GB, then failed), through
    # the API and through the CLI on a .npy file
    import tracemalloc
    x = np.zeros((3, 200000))
    tracemalloc.start()
    with pytest.raises(InputError, match=r"shape \(3, 200000\).*pass data.T"):
        allan_deviation(x, FS)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50e6
    np.save(tmp_path / "t.npy", x)
    assert main(["allan", str(tmp_path / "t.npy"), "--rate", "50", "-o", str(tmp_path / "a.json")]) == 2
    err = capsys.readouterr().err
    assert "200000 channels" in err and "transposed" in err and err.count("\n") == 1


def test_moving_log_warned(tmp_path, capsys):
    from strapdown.sensors import simulate
    for profile, moves in (("random", True), ("static", False)):
        rec = simulate(profile, rate=50.0, duration=120.0, seed=3)
        f = tmp_path / f"{profile}.csv"
        write_csv(rec, f)
        assert main(["allan", str(f), "-o", str(tmp_path / f"{profile}.json")]) == 0
        err = capsys.readouterr().err
        assert ("the gyroscope moves" in err) == moves, err


@pytest.mark.parametrize("kw,msg", [({"ci": 2.0}, "ci must be a probability"),
                                    ({"ci": -1}, "ci must be a probability"),
                                    ({"threads": -3}, "threads must be a whole number >= 1"),
                                    ({"threads": 1.5}, "threads must be a whole number >= 1")])
def test_bad_ci_and_threads_are_refused(kw, msg):
    """A ci outside (0, 1) would give NaN or inf bounds, and a thread count below 1 is not
    clamped in silence: one line each."""
    x = np.random.default_rng(0).normal(size=(2000, 2))
    with pytest.raises(InputError, match=msg):
        allan_deviation(x, 50.0, **kw)


def test_rate_as_text_is_refused():
    with pytest.raises(InputError, match="rate must be a number of Hz, got '50'"):
        allan_deviation(np.zeros((1000, 1)), "50")
