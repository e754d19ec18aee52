"""ROS 1 (.bag) and ROS 2 (directory, .db3, .mcap) bags through `rosbags`:
sensor_msgs/Imu (angular_velocity rad/s, linear_acceleration m/s^2) and
sensor_msgs/MagneticField (tesla -> uT). The magnetometer is held at its last
value on the IMU timestamps (what a real-time filter sees)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import Fix, InputError
from . import units
from ._checks import finish

IMU = "sensor_msgs/msg/Imu"
MAG = "sensor_msgs/msg/MagneticField"


def _stamp(msg, fallback_ns: int) -> int:
    # integer ns: a float of Unix seconds only resolves ~0.2 us
    s = msg.header.stamp
    ns = int(s.sec) * 1_000_000_000 + int(s.nanosec)
    return ns if ns > 0 else int(fallback_ns)


def read_bag(path: str | Path, topic=None, gyr_unit=None, acc_unit=None, mag_unit=None,
             require_mag: bool = True):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    src = path.name
    if path.is_file() and path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
        path = path.parent  # a ROS 2 bag is its directory; accept its storage file too
    topics = [topic] if isinstance(topic, str) else list(topic or [])
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as e:  # noqa: BLE001 - rosbags raises its own error types per format
        raise InputError(f"{src}: not a readable ROS bag ({type(e).__name__}: {e})")
    try:
        conns = reader.connections
        listing = ", ".join(f"{c.topic} [{c.msgtype}]" for c in conns) or "none"

        def pick(msgtype: str, what: str, required: bool):
            cands = [c for c in conns if c.msgtype == msgtype]
            if topics:
                chosen = [c for c in cands if c.topic in topics]
                if not chosen and cands and required:
                    raise InputError(f"{src}: none of the topics {', '.join(topics)} is a {what} "
                                     f"topic (topics: {listing})", Fix("topic", "NAME", "choose with"))
                cands = chosen
            names = sorted({c.topic for c in cands})
            if len(names) > 1:
                raise InputError(f"{src}: several {what} topics ({', '.join(names)})",
                                 Fix("topic", "NAME", "choose with"))
            if not names:
                if required:
                    raise InputError(f"{src}: no {what} topic (topics: {listing})")
                return []
            return [c for c in cands if c.topic == names[0]]

        imu_c = pick(IMU, "sensor_msgs/Imu", True)
        mag_c = pick(MAG, "sensor_msgs/MagneticField", require_mag)
        imu_t, gyr, acc = [], [], []
        for c, ts, raw in reader.messages(connections=imu_c):
            m = reader.deserialize(raw, c.msgtype)
            imu_t.append(_stamp(m, ts))
            gyr.append((m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z))
            acc.append((m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z))
        mag_t, mag = [], []
        # messages(connections=[]) would mean *all* connections
        for c, ts, raw in (reader.messages(connections=mag_c) if mag_c else ()):
            m = reader.deserialize(raw, c.msgtype)
            mag_t.append(_stamp(m, ts))
            mag.append((m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z))
    finally:
        reader.close()
    if not imu_t:
        raise InputError(f"{src}: topic {imu_c[0].topic} holds no messages")
    # bag order is receive order; sort by header stamp (stable: equal stamps keep order)
    t_ns = np.asarray(imu_t, dtype=np.int64)
    t0_ns = int(t_ns.min())
    t = (t_ns - t0_ns) * 1e-9
    o = np.argsort(t, kind="stable")
    t, gyr, acc = t[o], np.asarray(gyr)[o], np.asarray(acc)[o]
    n = len(t)
    magi = np.full((n, 3), np.nan)
    if mag_t:
        mt = (np.asarray(mag_t, dtype=np.int64) - t0_ns) * 1e-9
        mo = np.argsort(mt, kind="stable")
        mt, mv = mt[mo], np.asarray(mag)[mo] * 1e6  # T -> uT
        j = np.searchsorted(mt, t, side="right") - 1  # last magnetometer sample at or before t
        ok = j >= 0
        magi[ok] = mv[j[ok]]
    # the message units are fixed by REP 103/145; options exist only to fix bad publishers
    gyr = gyr * units.factor("gyr", gyr_unit)
    acc = acc * units.factor("acc", acc_unit)
    if mag_unit is not None:
        magi = magi * 1e-6 * units.factor("mag", mag_unit)  # raw numbers were in mag_unit
    meta = {"format": "rosbag", "path": str(path), "t0_unix_s": t0_ns * 1e-9, "imu_topic": imu_c[0].topic,
            "mag_topic": mag_c[0].topic if mag_c else None, "mag_messages": len(mag_t),
            "units": {"t": "s", "gyr": "rad/s", "acc": "m/s2", "mag": "uT"}, "warnings": []}
    if not mag_c:
        meta["warnings"].append("no magnetometer topic (mag is NaN)")
    return finish(t, gyr, acc, magi, source=src, meta=meta, mag_optional=not require_mag)
