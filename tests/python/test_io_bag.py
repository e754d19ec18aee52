"""ROS 1 and ROS 2 bags: written here with rosbags, read back by strapdown.io."""
import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

import strapdown.io as sio
from strapdown.errors import InputError

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def _header(t_ns, frame="imu"):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9,
                                    nanosec=t_ns % 10**9), frame_id=frame)


def _v3(v):
    return T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _imu(t_ns, w, a):
    return T["sensor_msgs/msg/Imu"](header=_header(t_ns), orientation=T["geometry_msgs/msg/Quaternion"](
        x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.full(9, -1.0), angular_velocity=_v3(w),
        angular_velocity_covariance=np.zeros(9), linear_acceleration=_v3(a),
        linear_acceleration_covariance=np.zeros(9))


def _mag(t_ns, b):
    return T["sensor_msgs/msg/MagneticField"](header=_header(t_ns), magnetic_field=_v3(b),
                                              magnetic_field_covariance=np.zeros(9))


N, T0 = 50, 1_700_000_000 * 10**9
W = np.column_stack([np.linspace(0, 1, N), np.zeros(N), -np.ones(N)])
A = np.tile([0.1, 0.2, 9.8], (N, 1))


def _write(path, ros1, imu_topics=("/imu/data",), mag=True, mcap=False):
    if ros1:
        from rosbags.rosbag1 import Writer
        ser, w = TS.serialize_ros1, Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
        ser, w = TS.serialize_cdr, Writer(path, version=9, storage_plugin=plugin)
    with w:
        for topic in imu_topics:
            c = w.add_connection(topic, "sensor_msgs/msg/Imu", typestore=TS)
            for i in range(N):
                t = T0 + i * 10_000_000  # 100 Hz
                w.write(c, t, ser(_imu(t, W[i], A[i]), "sensor_msgs/msg/Imu"))
        if mag:
            c = w.add_connection("/imu/mag", "sensor_msgs/msg/MagneticField", typestore=TS)
            for i in range(0, N, 5):  # 20 Hz, starting 5 ms after the first IMU sample
                t = T0 + i * 10_000_000 + 5_000_000
                w.write(c, t, ser(_mag(t, [20e-6 + i * 1e-7, 0.0, 45e-6]), "sensor_msgs/msg/MagneticField"))


@pytest.mark.parametrize("ros1, mcap", [(True, False), (False, False), (False, True)],
                         ids=["ros1", "ros2-sqlite3", "ros2-mcap"])
def test_bag_roundtrip(tmp_path, ros1, mcap):
    path = tmp_path / ("log.bag" if ros1 else "log2")
    _write(path, ros1, mcap=mcap)
    if not ros1:  # the storage file inside the bag directory is accepted too
        storage = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
        assert len(sio.load(storage)) == N
    rec = sio.load(path)
    assert rec.meta["format"] == "rosbag" and rec.meta["imu_topic"] == "/imu/data"
    assert len(rec) == N and rec.rate == pytest.approx(100.0)
    np.testing.assert_allclose(rec.t, np.arange(N) * 0.01, atol=1e-9)
    np.testing.assert_allclose(rec.gyr, W)
    np.testing.assert_allclose(rec.acc, A)
    # tesla -> uT, held at the latest magnetometer sample; none before the first one
    assert np.isnan(rec.mag[0]).all() and rec.meta["nan_rows"]["mag"] == 1
    np.testing.assert_allclose(rec.mag[1], [20.0, 0, 45.0])
    np.testing.assert_allclose(rec.mag[6], [20.5, 0, 45.0])
    assert rec.meta["t0_unix_s"] == pytest.approx(T0 * 1e-9)


def test_bag_topic_choice(tmp_path):
    path = tmp_path / "two.bag"
    _write(path, True, imu_topics=("/imu/a", "/imu/b"))
    with pytest.raises(InputError, match="several sensor_msgs/Imu topics"):
        sio.load(path)
    rec = sio.load(path, topic=["/imu/b", "/imu/mag"])
    assert rec.meta["imu_topic"] == "/imu/b"
    with pytest.raises(InputError, match="none of the topics /nope.*choose with topic"):
        sio.load(path, topic="/nope")


def test_not_a_bag(tmp_path):
    p = tmp_path / "x.bag"
    p.write_bytes(b"not a bag at all")
    with pytest.raises(InputError, match="not a readable ROS bag"):
        sio.load(p)


def test_bag_without_magnetometer(tmp_path):
    path = tmp_path / "nomag"
    _write(path, False, mag=False)
    with pytest.raises(InputError, match="no sensor_msgs/MagneticField topic"):
        sio.load(path)
    rec = sio.load(path, require_mag=False)
    assert np.isnan(rec.mag).all() and "no magnetometer" in rec.meta["warnings"][0]
