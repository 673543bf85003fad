"""RealSense ROS1 bags: the two real librealsense bags and generated ones of every layout."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fixture_paths import LEROBOT_BAG, LIBREALSENSE_BAG, needs_fixtures
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rsdata.converters import realsense_ros1
from rsdata.errors import SourceError
from rsdata.samples.realsense_bag import BagSpec, frame_pixels, write_realsense_bag


def bag_images(path: Path, strip_trailing: int = 0) -> dict[str, list[np.ndarray]]:
    """Images of a bag decoded independently with rosbags' generic deserialiser."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    out: dict[str, list[np.ndarray]] = {"color": [], "depth": []}
    with Reader(path) as reader:
        types = {}
        for c in reader.connections:
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        ts.register(types)
        conns = [c for c in reader.connections if c.topic.endswith("image/data")]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = ts.deserialize_ros1(raw[: len(raw) - strip_trailing] if strip_trailing else raw, conn.msgtype)
            if msg.encoding == "mono16":
                out["depth"].append(msg.data.view(np.uint16).reshape(msg.height, msg.width))
            else:
                out["color"].append(msg.data.reshape(msg.height, msg.width, 3))
    return out


@needs_fixtures
@pytest.mark.parametrize(("bag", "trailing", "version"), [(LIBREALSENSE_BAG, 0, "3"), (LEROBOT_BAG, 4, "4")])
def test_real_bags_give_exact_pixels_intrinsics_and_depth_scale(bag: Path, trailing: int, version: str) -> None:
    rec = realsense_ros1.open_recording(bag)
    assert rec.stream_metadata["file_version"] == version
    frames = list(rec.frames())
    expected = bag_images(bag, trailing)
    for stream in ("color", "depth"):
        got = [f.image for f in frames if f.stream == stream]
        assert len(got) == len(expected[stream]) > 0
        for a, b in zip(got, expected[stream], strict=True):
            assert np.array_equal(a, b)
    depth = rec.stream("depth")
    assert depth is not None and depth.depth_scale == pytest.approx(0.001)
    assert depth.intrinsics is not None and depth.intrinsics.fx > 300
    assert rec.device["Name"] == "Intel RealSense D435"


@needs_fixtures
def test_relative_bag_timestamps_are_put_on_the_wall_clock() -> None:
    frames = list(realsense_ros1.open_recording(LIBREALSENSE_BAG).frames())
    first_depth = next(f for f in frames if f.stream == "depth")
    # system_time metadata of that frame: 1534232519732.935547 ms
    assert first_depth.timestamp_ns == 1_534_232_519_732_935_547
    assert first_depth.sensor_timestamp_ns == 360_815_089_000
    assert first_depth.frame_counter == 169


def test_lerobot_v4_images_have_four_trailing_bytes_that_generic_parsing_rejects() -> None:
    if not LEROBOT_BAG.exists():
        pytest.skip("../shared/fixtures is absent: real-fixture test skipped")
    with pytest.raises(Exception, match="size mismatch"):
        bag_images(LEROBOT_BAG, strip_trailing=0)


@pytest.mark.parametrize("version", [3, 4])
@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_generated_bags_round_trip_exactly(tmp_path: Path, version: int, compression: str) -> None:
    spec = BagSpec(frames=4, width=64, height=48, file_version=version, compression=compression, drop=(2,))
    bag = write_realsense_bag(tmp_path / "x.bag", spec)
    assert realsense_ros1.detect(bag)
    frames = list(realsense_ros1.open_recording(bag).frames())
    assert [f.frame_counter for f in frames if f.stream == "color"] == [0, 1, 3, 4]
    for f in frames:
        rgb, depth = frame_pixels(f.frame_counter, spec)
        assert np.array_equal(f.image, rgb if f.stream == "color" else depth)
    stamps = [f.timestamp_ns for f in frames if f.stream == "depth"]
    assert stamps[0] == 1_700_000_000_000_000_000
    assert stamps == sorted(stamps)


def test_imu_streams_keep_their_own_rates(tmp_path: Path) -> None:
    bag = write_realsense_bag(tmp_path / "imu.bag", BagSpec(frames=6, width=32, height=24, imu=True))
    rec = realsense_ros1.open_recording(bag)
    assert rec.imu == ()  # the bag is read once: its IMU is gathered while the frames are iterated
    assert sum(1 for _ in rec.frames()) == 12
    imu = {s.sensor: s for s in rec.imu}
    accel, gyro = imu["accel"], imu["gyro"]
    assert np.median(np.diff(accel.timestamp_ns)) == 5_000_000  # 200 Hz
    assert np.median(np.diff(gyro.timestamp_ns)) == 2_500_000  # 400 Hz
    assert accel.xyz[:, 1] == pytest.approx(-9.81)


def test_pyrealsense2_plays_the_generated_bag(tmp_path: Path) -> None:
    pytest.importorskip("pyrealsense2", exc_type=ImportError)
    spec = BagSpec(frames=5, width=640, height=480)
    bag = write_realsense_bag(tmp_path / "play.bag", spec)
    script = f"""
import numpy as np, pyrealsense2 as rs
from rsdata.samples.realsense_bag import BagSpec, frame_pixels
spec = BagSpec(frames=5, width=640, height=480)
cfg = rs.config(); cfg.enable_device_from_file({str(bag)!r}, repeat_playback=False)
pipe = rs.pipeline(); profile = pipe.start(cfg); profile.get_device().as_playback().set_real_time(False)
seen = 0
while True:
    ok, fs = pipe.try_wait_for_frames(2000)
    if not ok: break
    d = fs.get_depth_frame()
    if d:
        assert np.array_equal(np.asanyarray(d.get_data()), frame_pixels(d.get_frame_number(), spec)[1])
        seen += 1
pipe.stop()
print(seen, profile.get_device().first_depth_sensor().get_depth_scale())
"""
    # librealsense playback runs in a child so a native crash cannot take pytest down.
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    seen, scale = done.stdout.split()
    assert int(seen) >= 3
    assert float(scale) == pytest.approx(0.001)


def test_a_damaged_bag_is_a_located_source_error(tmp_path: Path) -> None:
    bag = write_realsense_bag(tmp_path / "bad.bag", BagSpec(frames=3, width=64, height=48))
    data = bytearray(bag.read_bytes())
    del data[len(data) // 2 :]
    bag.write_bytes(bytes(data))
    with pytest.raises(SourceError, match=r"bad\.bag"):
        rec = realsense_ros1.open_recording(bag)
        list(rec.frames())


def test_parse_image_rejects_wrong_lengths() -> None:
    header = struct.pack("<IIII", 0, 0, 0, 0)
    body = struct.pack("<III", 2, 2, 6) + b"mono16" + struct.pack("<BII", 0, 4, 8) + b"\0" * 8
    assert realsense_ros1.parse_image(header + body).trailing == b""
    assert realsense_ros1.parse_image(header + body + b"abcd").trailing == b"abcd"
    with pytest.raises(ValueError, match="declares"):
        realsense_ros1.parse_image(header + body + b"ab")


def test_a_non_realsense_bag_is_not_detected(tmp_path: Path) -> None:
    other = tmp_path / "other.bag"
    other.write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 100)
    assert not realsense_ros1.detect(tmp_path / "missing.bag")
    assert realsense_ros1.detect(other)  # damaged: claimed so open_recording can explain
    with pytest.raises(SourceError):
        realsense_ros1.open_recording(other)
