"""PC decoder of the board protocol: CRC, resync after garbage, counting of dropped
and corrupted frames, never an exception, on random corruption."""
import struct

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from strapdown.io import serial_protocol as sp


def est_frame(seq, t_us, q=(1.0, 0.0, 0.0, 0.0), counts=tuple(range(9))):
    pl = struct.pack("<BBBHH9h4f", 0, 0, sp.MODES["ekf"], 0, 1234, *counts, *q)
    return sp.encode_frame(sp.EST, seq, t_us, pl)


def raw_frame(seq, t_us, counts):
    return sp.encode_frame(sp.RAW, seq, t_us, struct.pack("<BH9h", 0, 0, *counts))


def test_crc_check_value_and_layout():
    assert sp.crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE, same as src/sd_protocol.c
    f = est_frame(7, 1000)
    assert f[:2] == sp.SYNC and f[2] == sp.EST and f[3] == sp.PAYLOAD_LEN[sp.EST]
    assert len(f) == sp.OVERHEAD + sp.PAYLOAD_LEN[sp.EST]


def test_config_round_trip():
    cfg = {"mode": "ekf_rw", "rate_hz": 100, "mag_ref": [17.0, -6.5, -13.9],
           "mag_offset": [1.0, 2.0, 3.0], "p0_bias": 1e-4}
    frames = sp.Decoder().feed(sp.config_frame(cfg))
    assert len(frames) == 1 and frames[0].name == "config"
    back = frames[0].fields
    assert back["mode"] == "ekf_rw" and back["rate_hz"] == 100
    assert np.allclose(back["mag_ref"], cfg["mag_ref"], rtol=1e-6)
    assert back["mag_soft"] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    with pytest.raises(ValueError):
        sp.pack_config({"mag_ref": [1.0, 2.0]})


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
    hello = struct.pack("<BBBBIfff", 1, 1, 7, 7, 16000000, 0.5, 0.25, 0.125)
    ack = bytes([1]) + sp.pack_config({"mag_offset": [1.0, 0.0, 0.0],
                                       "mag_soft": [2.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]})
    counts = (2, 4, 6, 8, 10, 12, 16, 24, 32)
    frames = sp.Decoder().feed(sp.encode_frame(sp.HELLO, 0, 0, hello)
                               + sp.encode_frame(sp.CONFIG_ACK, 1, 0, ack)
                               + raw_frame(2, 4_294_967_000, counts) + raw_frame(3, 500, counts))
    rows = [r for r in (conv.row(f) for f in frames) if r is not None]
    assert conv.config["source"] == "frame"
    assert np.allclose(rows[0]["acc"], [1, 2, 3]) and np.allclose(rows[0]["gyr"], [2, 2.5, 3])
    assert np.allclose(rows[0]["mag"], [2 * (2 - 1), 3, 4])
    assert rows[1]["t"] > rows[0]["t"]  # 32-bit microsecond clock unwrapped
