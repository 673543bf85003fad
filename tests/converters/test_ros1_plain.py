"""The struct parsers of ROS1 Imu and KeyValue read what rosbags' deserialiser reads, and refuse what it refuses.

Oracle: rosbags deserialising the same bytes, with the typestore built from the bag's own
message definitions (real librealsense bags, and generated ones with IMU).
"""

from __future__ import annotations

import struct
from contextlib import closing
from pathlib import Path

import pytest
from fixture_paths import FIXTURES, needs_fixtures
from rosbags.highlevel import AnyReader
from rosbags.highlevel.anyreader import AnyReaderError

from rsdata.converters import ros1_plain
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag

REAL_BAGS = [
    "IntelRealSense+librealsense/unit-tests/resources/single_depth_color_640x480.bag",
    "huggingface+lerobot/tests/artifacts/cameras/test_rs.bag",
]


def messages_of(bag: Path, digest: str) -> tuple[AnyReader, list[tuple[str, bytes]]]:
    reader = AnyReader([bag])
    reader.open()
    conns = [c for c in reader.connections if c.digest == digest]
    return reader, [(c.msgtype, bytes(raw)) for c, _t, raw in reader.messages(connections=conns)]


def check_key_values(bag: Path) -> int:
    reader, msgs = messages_of(bag, ros1_plain.KEY_VALUE_MD5)
    with closing(reader):
        for msgtype, raw in msgs:
            msg = reader.deserialize(raw, msgtype)
            assert ros1_plain.key_value(raw) == (msg.key, msg.value)
    return len(msgs)


def check_imu(bag: Path) -> int:
    reader, msgs = messages_of(bag, ros1_plain.IMU_MD5)
    with closing(reader):
        for msgtype, raw in msgs:
            msg = reader.deserialize(raw, msgtype)
            stamp, angular, linear = ros1_plain.imu(raw)
            assert stamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            assert angular == (msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z)
            assert linear == (msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z)
    return len(msgs)


@needs_fixtures
@pytest.mark.parametrize("name", REAL_BAGS, ids=lambda n: Path(n).name)
def test_real_librealsense_key_values_read_as_rosbags_reads_them(name: str) -> None:
    assert check_key_values(FIXTURES / name) > 50


def test_generated_imu_and_key_values_read_as_rosbags_reads_them(tmp_path: Path) -> None:
    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=6, imu=True))
    assert check_imu(bag) > 20
    assert check_key_values(bag) > 20


def test_a_negative_or_large_stamp_reads_as_rosbags_reads_it(tmp_path: Path) -> None:
    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=2, imu=True))
    reader, msgs = messages_of(bag, ros1_plain.IMU_MD5)
    with closing(reader):
        msgtype, raw = msgs[0]
        mutated = bytearray(raw)
        struct.pack_into("<I", mutated, 4, 0xFFFFFFF0)  # header.stamp.sec: int32 in rosbags' types
        msg = reader.deserialize(bytes(mutated), msgtype)
        assert msg.header.stamp.sec == -16
        assert ros1_plain.imu(bytes(mutated))[0] == -16 * 10**9 + msg.header.stamp.nanosec


@pytest.mark.parametrize("cut", ["short", "long", "length"])
def test_damaged_messages_are_refused_by_both(tmp_path: Path, cut: str) -> None:
    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=2, imu=True))
    for digest, parse in ((ros1_plain.IMU_MD5, ros1_plain.imu), (ros1_plain.KEY_VALUE_MD5, ros1_plain.key_value)):
        reader, msgs = messages_of(bag, digest)
        with closing(reader):
            msgtype, raw = msgs[0]
            damaged = {"short": raw[:-3], "long": raw + b"\0", "length": b"\xff\xff\xff\x7f" + raw[4:]}[cut]
            if digest == ros1_plain.IMU_MD5 and cut == "length":  # the first uint32 is seq: damage frame_id's length
                damaged = raw[:12] + b"\xff\xff\xff\x7f" + raw[16:]
            with pytest.raises(AnyReaderError):
                reader.deserialize(damaged, msgtype)
            with pytest.raises(ValueError):
                parse(damaged)
