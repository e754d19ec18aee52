"""PC decoder of the board protocol: CRC, resync after garbage, counting of dropped
and corrupted frames, never an exception, on random corruption."""
import struct

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from strapdown.errors import InputError
from strapdown.io import serial_protocol as sp


DEFAULT_HASH = sp.calib_hash(sp.default_calib())


def est_frame(seq, t_us, q=(1.0, 0.0, 0.0, 0.0), counts=tuple(range(9)), cal_hash=DEFAULT_HASH):
    pl = struct.pack("<BBBHH9h4fBH3h", 0, 0, sp.MODES["ekf"], 0, 1234, *counts, *q, 0, cal_hash,
                     0, 0, 0)
    return sp.encode_frame(sp.EST, seq, t_us, pl)


def raw_frame(seq, t_us, counts, cal=0, cal_hash=DEFAULT_HASH, goff16=(0, 0, 0)):
    return sp.encode_frame(sp.RAW, seq, t_us, struct.pack("<BH9hBH3h", 0, 0, *counts, cal, cal_hash,
                                                          *goff16))


def test_crc_check_value_and_layout():
    assert sp.crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE, same as src/sd_protocol.c
    f = est_frame(7, 1000)
    assert f[:2] == sp.SYNC and f[2] == sp.EST and f[3] == sp.PAYLOAD_LEN[sp.EST]
    assert len(f) == sp.OVERHEAD + sp.PAYLOAD_LEN[sp.EST]


def test_config_round_trip():
    cfg = {"mode": "ekf_rw", "rate_hz": 100, "mag_ref": [17.0, -6.5, -13.9],
           "mag_offset": [1.0, 2.0, 3.0], "p0_bias": 1e-4}
    frames = sp.Decoder().feed(sp.config_frame(cfg))
    # the calibration keys travel in a CALIB frame ahead of the CONFIG that ends the wait
    assert [f.name for f in frames] == ["calib", "config"]
    back = frames[1].fields
    assert back["mode"] == "ekf_rw" and back["rate_hz"] == 100
    assert np.allclose(back["mag_ref"], cfg["mag_ref"], rtol=1e-6)
    cal = frames[0].fields
    assert cal["mag_offset"] == [1.0, 2.0, 3.0] and cal["mag_matrix"] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    assert cal["acc_matrix"] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0] and cal["save"] == 0
    assert [f.name for f in sp.Decoder().feed(sp.config_frame({"rate_hz": 40}))] == ["config"]
    with pytest.raises(ValueError):
        sp.pack_config({"mag_ref": [1.0, 2.0]})
    with pytest.raises(ValueError, match="timer cannot make"):
        sp.config_frame({"rate_hz": 3})
    with pytest.raises(ValueError, match="unknown configuration"):
        sp.pack_config({"rate": 50})
    with pytest.raises(ValueError, match="singular"):
        sp.config_frame({"mag_soft": [1.0, 0, 0, 1.0, 0, 0, 0, 0, 1.0]})


def test_split_feeding_and_garbage():
    frames = [est_frame(k, 20000 * k) for k in range(20)]
    stream = b"\x00\xa5\xa5junk\xa5" + b"".join(frames[:10]) + b"\xa5\x5a\x11" + b"".join(frames[10:])
    dec = sp.Decoder()
    got = []
    for k in range(0, len(stream), 7):  # arbitrary chunking
        got += dec.feed(stream[k:k + 7])
    assert [f.seq for f in got] == list(range(20))
    assert dec.crc_errors <= 1 and dec.dropped == 0 and dec.garbage_bytes >= 8
    assert got[3].fields["q"] == (1.0, 0.0, 0.0, 0.0)


def test_random_corruption_counted():
    rng = np.random.default_rng(4)
    n = 2000
    frames = [est_frame(k & 0xFFFF, 20000 * k, q=tuple(rng.normal(size=4)),
                        counts=tuple(rng.integers(-4096, 4096, 9))) for k in range(n)]
    dropped = set(rng.choice(n, 50, replace=False).tolist()) - {0}
    corrupted = set(rng.choice(n, 80, replace=False).tolist()) - dropped - {0}
    parts = []
    for k, f in enumerate(frames):
        if k in dropped:
            continue
        f = bytearray(f)
        if k in corrupted:
            i = int(rng.integers(2, len(f)))
            f[i] ^= 1 << int(rng.integers(0, 8))
        parts.append(bytes(f))
        if rng.random() < 0.05:  # line noise between frames
            parts.append(rng.integers(0, 256, int(rng.integers(1, 30)), dtype=np.uint8).tobytes())
    dec = sp.Decoder()
    data = b"".join(parts)
    got = []
    for k in range(0, len(data), 64):
        got += dec.feed(data[k:k + 64])
    seqs = [f.seq for f in got]
    good = [k for k in range(n) if k not in dropped and k not in corrupted]
    # every intact frame decoded, in order, with its content
    assert seqs == good
    assert all(got[i].payload == frames[k][10:-2] for i, k in enumerate(good))
    # a corrupted header may hide as garbage, else it is a CRC error: never a frame
    assert dec.crc_errors <= len(corrupted)
    assert dec.crc_errors >= 0.8 * len(corrupted)
    # missing = dropped + corrupted, both seen as sequence gaps
    assert dec.dropped == len(dropped) + len(corrupted)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=600), st.integers(1, 64))
def test_never_raises_on_arbitrary_bytes(data, chunk):
    dec = sp.Decoder()
    conv = sp.SampleConverter()
    for k in range(0, len(data), chunk):
        for fr in dec.feed(data[k:k + chunk]):
            conv.row(fr)
    s = dec.stats()
    assert s["bytes"] == len(data)
    assert s["garbage_bytes"] <= len(data)


def test_converter_scales_and_calibrates():
    conv = sp.SampleConverter()
    hello = struct.pack("<BBBBIfffBBH", 3, 2, 7, 7, 16000000, 0.5, 0.25, 0.125, 1, 0, 0)
    cal = {"mag_offset": [1.0, 0.0, 0.0], "mag_matrix": [2.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
           "gyr_matrix": [1.0, 0.5, 0, 0, 1.0, 0, 0, 0, 2.0],
           "acc_offset": [0.0, 0.0, 1.0], "acc_matrix": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 0.5]}
    rec = sp.pack_calib(cal)
    h = sp.crc16(rec)
    ack = struct.pack("<BBH", 0, 2, h) + rec
    counts = (2, 4, 6, 8, 10, 12, 16, 24, 32)
    frames = sp.Decoder().feed(sp.encode_frame(sp.HELLO, 0, 0, hello)
                               + sp.encode_frame(sp.CALIB_ACK, 1, 0, ack)
                               + raw_frame(2, 4_294_967_000, counts, 2 | (2 << 2), h, (16, -32, 8))
                               + raw_frame(3, 500, counts))
    rows = [r for r in (conv.row(f) for f in frames) if r is not None]
    assert conv.calib["source"] == "host" and conv.calib["hash"] == h
    assert conv.hello["reset_cause"] == "power-on" and conv.wdt_resets == 0
    assert rows[0]["cal_src"] == "host" and rows[0]["gyr_cal"] == "startup"
    assert np.allclose(rows[0]["acc"], [1, 2, 0.5 * (3 - 1)])
    g = np.array([2 - 0.25, 2.5 + 0.5, 3 - 0.125])  # offsets in 1/16 count
    assert np.allclose(rows[0]["gyr_offset_only"], g)
    assert np.allclose(rows[0]["gyr"], [g[0] + 0.5 * g[1], g[1], 2 * g[2]])  # G after the offsets
    assert np.allclose(rows[0]["mag"], [2 * (2 - 1), 3, 4])
    assert np.allclose(rows[1]["mag"], [2, 3, 4]) and rows[1]["cal_src"] == "default"
    assert rows[1]["t"] > rows[0]["t"]  # 32-bit microsecond clock unwrapped


def status_frames(rec: bytes, h: int, seq0=0, **kw):
    """The STATUS frames that carry a calibration record."""
    out, n = [], sp.CAL_CHUNK
    for k in range(sp.CAL_CHUNKS):
        pl = struct.pack("<BBHBBHHHHHHHB", 1, 2, h, 2, 0x02, 0, 0, 0, 0, 0, 0, 0, k)
        out.append(sp.encode_frame(sp.STATUS, seq0 + k, 0, pl + rec[n * k:n * (k + 1)]))
    return out


def test_converter_learns_the_calibration_mid_stream():
    """No ACK seen (recorder started late): rows with an unknown hash have NaN gyr/acc/mag
    (raw kept), until the STATUS frames have carried the record; a stale chunk of another
    record is not mixed in."""
    rec = sp.pack_calib({"acc_offset": [0.5, 0.0, 0.0], "mag_matrix": [0, 1.0, 0, -1.0, 0, 0, 0, 0, 1.0]})
    h = sp.crc16(rec)
    other = sp.pack_calib({"mag_offset": [9.0, 0.0, 0.0]})  # differs from rec in chunk 2
    st = status_frames(rec, h)
    bad = bytearray(st[2])  # chunk 2 of another record under this hash (CRC of the frame fine)
    bad[10 + 21:10 + 21 + sp.CAL_CHUNK] = other[2 * sp.CAL_CHUNK:3 * sp.CAL_CHUNK]
    bad[-2:] = struct.pack("<H", sp.crc16(bytes(bad[2:-2])))
    conv = sp.SampleConverter()
    seq = [raw_frame(0, 0, (1,) * 9, 2, h), st[0], st[1], bytes(bad), *st[3:]]
    rows = [conv.row(f) for f in sp.Decoder().feed(b"".join(seq))]
    r0 = rows[0]
    assert not r0["cal_known"] and np.all(np.isnan(r0["acc"])) and np.all(np.isfinite(r0["acc_raw"]))
    assert np.all(np.isnan(r0["gyr"])) and np.all(np.isfinite(r0["gyr_raw"]))
    assert h not in conv.cals  # the stale chunk failed the hash
    rows = [conv.row(f) for f in sp.Decoder().feed(b"".join(status_frames(rec, h) +
                                                            [raw_frame(9, 0, (1,) * 9, 2, h)]))]
    r = rows[-1]
    assert r["cal_known"] and h in conv.cals
    lsb = sp.DEFAULT_SCALE
    assert np.allclose(r["acc"], [lsb["acc_lsb"] - 0.5, lsb["acc_lsb"], lsb["acc_lsb"]])
    assert np.allclose(r["mag"], [lsb["mag_lsb"], -lsb["mag_lsb"], lsb["mag_lsb"]])


def _vectors(tmp_path_factory):
    """The C protocol code, built with the system cc (no simavr needed)."""
    import shutil
    import subprocess
    from pathlib import Path
    repo = Path(__file__).resolve().parents[2]
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is needed (the C core is built with one)"
    exe = tmp_path_factory.mktemp("pv") / "proto_vectors"
    subprocess.run([cc, "-std=c99", "-O1", "-I", str(repo / "src"), "-o", str(exe),
                    str(repo / "tests/c/proto_vectors.c"), str(repo / "src/sd_protocol.c")],
                   check=True)
    return lambda *a: subprocess.run([str(exe), *a], check=True, capture_output=True,
                                     text=True).stdout.split("\n")


@pytest.fixture(scope="module")
def c_proto(tmp_path_factory):
    return _vectors(tmp_path_factory)


def test_c_and_python_agree_byte_for_byte(c_proto):
    """Frames encoded by src/sd_protocol.c decode in Python to the values the C program
    put in; Python's packing re-encodes them to the same bytes; the C unpacker takes
    Python's calibration record with the hash Python computes, and refuses what Python
    refuses. (Shifting a field in either side, e.g. the STATUS chunk at 20, fails here.)"""
    lines = [bytes.fromhex(x) for x in c_proto("frames") if x]
    frames = sp.Decoder().feed(b"".join(lines))
    assert [f.name for f in frames] == ["hello", "config_ack", "calib_ack", "status", "est"]
    hello, ack, cack, status, est = (f.fields for f in frames)
    assert hello["proto"] == sp.PROTO_VERSION == 3 and hello["wdt_resets"] == 3
    assert hello["reset_cause"] == "external+watchdog" and hello["f_cpu"] == 16_000_000
    assert ack["rate_hz"] == 40 and ack["mag_ref"] == [20.0, -6.5, 45.0] and ack["p0"] == 0.25
    assert ack["source"] == "frame" and ack["result"] == "ok" and ack["mode"] == "mekf"
    conf = {k: v for k, v in ack.items() if k not in ("source", "result")}
    assert sp.pack_config(conf) == lines[1][12:-2]  # same bytes from Python's packer
    cal = {k: cack[k] for k, _ in sp.CAL_FIELDS}
    assert cack["hash"] == sp.calib_hash(cal) and sp.pack_calib(cal) == cack["record"]
    assert cal["mag_matrix"][1] == pytest.approx(0.2) and cal["mag_matrix"][3] == 0.0
    # the gyro matrix, the record's last nine floats (a C/Python order mismatch fails here)
    assert cal["gyr_matrix"] == pytest.approx([1.0, 0, -0.006, 0, 1.015, 0, 0, 0, 1.0])
    assert status["cal_hash"] == cack["hash"] and status["chunk"] == 2
    assert status["data"] == cack["record"][2 * sp.CAL_CHUNK:3 * sp.CAL_CHUNK]
    assert (status["cfg_src"], status["cal_src"], status["gyr_cal"]) == ("eeprom", "host", "startup")
    assert [status[k] for k in ("wdt_resets", "late", "skipped", "rx_crc", "rx_bad", "i2c_err",
                                "bus_recoveries")] == [3, 11, 2, 4, 5, 6, 1]
    assert est["counts"] == tuple(100 * i - 400 for i in range(9)) and est["busy_us"] == 8123
    assert est["mode"] == "mekf" and est["missed"] == 7 and est["status"] == sp.ST_MAG_OVF
    assert (est["cal_src"], est["gyr_cal"], est["cal_hash"]) == ("eeprom", "rest", 0xBEEF)
    assert est["gyr_off16"] == (-37, 12, -1)
    # Python -> C: the board's unpacker and hash
    mine = {"gyr_offset": [0.01, -0.02, 0.003], "acc_offset": [0.1, 0.2, -0.3],
            "acc_matrix": [1.01, 0.002, 0, 0, 0.99, 0, 0.001, 0, 1.0], "mag_offset": [12, -3, 40],
            "mag_matrix": [0.9, 0.3, 0.0, -0.3, 0.9, 0.0, 0.0, 0.0, 1.1],
            "gyr_matrix": [1.02, 0.007, -0.004, 0.003, 0.99, 0.0, 0.0, -0.005, 1.01]}
    res, h = c_proto("calib", sp.pack_calib(mine).hex())[0].split()
    assert res == "0" and int(h, 16) == sp.calib_hash(mine)
    rec = sp.pack_calib(mine)
    sing = rec[:4 * 21] + rec[4 * 18:4 * 21] * 2 + rec[4 * 27:]
    assert c_proto("calib", sing.hex())[0].split()[0] == "4"  # singular: refused
    gsing = rec[:4 * 33] + rec[4 * 30:4 * 33]  # gyro matrix row 2 = row 1
    assert c_proto("calib", gsing.hex())[0].split()[0] == "4"
    with pytest.raises(InputError, match="gyr_matrix is singular"):
        sp.pack_calib(dict(mine, gyr_matrix=[1.0, 0, 0, 0, 1.0, 0, 0, 1.0, 0.0 + 1e-3]))
    assert c_proto("calib", sp.pack_calib(mine)[:-1].hex())[0].split()[0] == "2"  # short
    assert c_proto("config", sp.pack_config({"mode": "ekf_rw", "rate_hz": 40}).hex())[0] == "ok 2 40 45"
    # the rates both sides accept
    c_rates = [int(x) for x in c_proto("rates")[0].split()]
    assert c_rates == [r for r in range(1, 601) if sp.rate_ok(r)]
    assert c_rates[0] == 4 and c_rates[-1] == 500
