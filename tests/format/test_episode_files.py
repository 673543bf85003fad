"""What lands on disk: MCAP channels Foxglove knows, exact depth, colour per codec, the index."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from fixture_paths import LEROBOT_BAG, LIBREALSENSE_BAG, needs_fixtures
from mcap.reader import make_reader

from rsdata.converters import realsense_ros1
from rsdata.dataset import Dataset
from rsdata.errors import SourceError
from rsdata.format.episode_writer import EpisodeWriter, WriteOptions
from rsdata.format.records import COLOR, DEPTH, Frame, Recording, StreamSpec
from rsdata.ingest import ingest
from rsdata.samples.realsense_bag import BagSpec, frame_pixels, write_realsense_bag

FOXGLOVE_SCHEMAS = {
    "foxglove.CompressedImage",
    "foxglove.CompressedVideo",
    "foxglove.RawImage",
    "foxglove.CameraCalibration",
    "foxglove.JointStates",
}


def channels_of(mcap: Path) -> dict[str, tuple[str, str, int]]:
    """topic -> (schema name, schema encoding, message count), read with the mcap library."""
    with mcap.open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        out = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas[ch.schema_id]
            out[ch.topic] = (schema.name, schema.encoding, counts.get(cid, 0))
        assert sum(1 for _ in reader.iter_messages()) == sum(counts.values())
    return out


def assert_foxglove_channels(mcap: Path) -> dict[str, tuple[str, str, int]]:
    channels = channels_of(mcap)
    for topic, (name, encoding, _n) in channels.items():
        assert (encoding == "protobuf" and name in FOXGLOVE_SCHEMAS) or encoding == "jsonschema", topic
    return channels


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> tuple[BagSpec, Path]:
    root = tmp_path_factory.mktemp("gen")
    spec = BagSpec(frames=40, width=160, height=120, drop=(7,), imu=True)
    return spec, write_realsense_bag(root / "scene.bag", spec)


@pytest.mark.parametrize("codec", ["jpeg", "png", "h264"])
def test_every_codec_gives_exact_depth_and_colour_within_its_tolerance(
    tmp_path: Path, generated: tuple[BagSpec, Path], codec: str
) -> None:
    spec, bag = generated
    ingest([bag], tmp_path / "ds", WriteOptions(codec=codec))
    ep = Dataset(tmp_path / "ds").episode("scene")
    channels = assert_foxglove_channels(ep.mcap_path)
    assert channels["/color/image"][0] == ("foxglove.CompressedVideo" if codec == "h264" else "foxglove.CompressedImage")
    assert channels["/depth/image"][0] == "foxglove.RawImage"
    assert channels["/imu/accel"][1] == "jsonschema"
    counters = ep.stream_frames("color")["frame_counter"].tolist()
    colour = ep.color(0, len(counters))
    depth = ep.depth(0, len(counters))
    for i, n in enumerate(counters):
        rgb, dep = frame_pixels(n, spec)
        assert np.array_equal(depth[i], dep)
        err = np.abs(colour[i].astype(int) - rgb.astype(int)).mean()
        if codec == "png":
            assert err == 0
        else:
            assert err < 4.0, (codec, i, err)


def test_random_access_matches_sequential_decode_for_h264(tmp_path: Path, generated: tuple[BagSpec, Path]) -> None:
    _spec, bag = generated
    ingest([bag], tmp_path / "ds", WriteOptions(codec="h264", gop=10))
    ep = Dataset(tmp_path / "ds").episode("scene")
    rows = ep.stream_frames("color")
    assert rows["keyframe_index"].tolist()[:12] == [0] * 10 + [10, 10]
    everything = ep.color(0, len(rows))
    for i in (0, 9, 10, 23, len(rows) - 1):
        assert np.array_equal(ep.color(i)[0], everything[i])
    assert np.array_equal(ep.color(13, 17), everything[13:17])


def test_gaps_are_recorded_never_renumbered(tmp_path: Path, generated: tuple[BagSpec, Path]) -> None:
    _spec, bag = generated
    ingest([bag], tmp_path / "ds")
    rows = Dataset(tmp_path / "ds").episode("scene").stream_frames("color")
    assert rows["frame_counter"].tolist()[6:9] == [6, 8, 9]
    assert rows["gap_before"].tolist()[6:9] == [0, 1, 0]
    assert rows["frame_index"].tolist() == list(range(40))
    assert (rows["pair_index"] == rows["frame_index"]).all()  # depth 1 ms before colour: paired


def test_joints_attach_in_time_and_align_when_read(tmp_path: Path) -> None:
    from rsdata.samples.wam_log import write_wam_json

    log = write_wam_json(tmp_path / "wam.json", n=250)
    ingest([log], tmp_path / "ds")
    ep = Dataset(tmp_path / "ds").episode("wam")
    channels = assert_foxglove_channels(ep.mcap_path)
    assert channels["/joints"] == ("foxglove.JointStates", "protobuf", 250)
    joints = ep.joints()
    assert joints is not None and joints.position.shape == (250, 7)


@needs_fixtures
@pytest.mark.parametrize("bag", [LIBREALSENSE_BAG, LEROBOT_BAG])
def test_real_bags_ingest_with_exact_depth_and_recorded_calibration(tmp_path: Path, bag: Path) -> None:
    report = ingest([bag], tmp_path / "ds")
    assert not report.failed
    ds = Dataset(tmp_path / "ds")
    ep = ds.episode(0)
    source = [f for f in realsense_ros1.open_recording(bag).frames()]
    depth_src = [f.image for f in source if f.stream == "depth"]
    colour_src = [f.image for f in source if f.stream == "color"]
    assert np.array_equal(ep.depth(0, len(depth_src)), np.stack(depth_src))
    colour = ep.color(0, len(colour_src)).astype(int)
    assert np.abs(colour - np.stack(colour_src).astype(int)).mean() < 3.0  # JPEG q90
    assert ep.info["depth_scale"] == pytest.approx(0.001)
    streams = {s["name"]: s for s in ep.info["streams"]}
    assert streams["color"]["intrinsics"]["fx"] > 600
    channels = assert_foxglove_channels(ep.mcap_path)
    assert channels["/depth/calibration"][0] == "foxglove.CameraCalibration"
    assert ds.verify() == []


@needs_fixtures
def test_real_bag_colour_is_exact_with_the_lossless_codec(tmp_path: Path) -> None:
    ingest([LEROBOT_BAG], tmp_path / "ds", WriteOptions(codec="png"))
    ep = Dataset(tmp_path / "ds").episode(0)
    source = [f.image for f in realsense_ros1.open_recording(LEROBOT_BAG).frames() if f.stream == "color"]
    assert np.array_equal(ep.color(0, 5), np.stack(source))


def _recording(tmp_path: Path, frames: list[Frame]) -> Recording:
    streams = (StreamSpec("color", COLOR, 8, 6, fps=30.0), StreamSpec("depth", DEPTH, 8, 6, fps=30.0, encoding="16UC1"))
    return Recording(source=tmp_path / "made.bag", kind="test", episode="made", streams=streams,
                     frames=lambda: iter(frames))


def _frame(stream: str, ms: int, counter: int | None, sensor: int | None) -> Frame:
    image = np.zeros((6, 8, 3), np.uint8) if stream == "color" else np.zeros((6, 8), np.uint16)
    return Frame(stream, ms * 10**6, image, frame_counter=counter, sensor_timestamp_ns=sensor)


def test_frames_table_keeps_missing_counters_and_sensor_times_as_nulls(tmp_path: Path) -> None:
    # Colour at 0, 33, 100 ms (one frame dropped before the third: 67 ms at 30 fps is two periods);
    # depth at 1 and 34 ms only. Hand-computed: colour 0 pairs depth 0, colour 1 depth 1, colour 2 none
    # (66 ms from depth 1, tolerance 16.7 ms); depth's counters are missing, so its gaps come from time.
    frames = [
        _frame("color", 0, 10, 5), _frame("depth", 1, None, None), _frame("color", 33, 11, None),
        _frame("depth", 34, None, 7), _frame("color", 100, 12, 9),
    ]
    writer = EpisodeWriter(_recording(tmp_path, frames), tmp_path / "ep", WriteOptions(codec="png"))
    row = writer.write()
    table = pq.read_table(tmp_path / "ep" / "frames.parquet").to_pydict()
    assert table["stream"] == ["color"] * 3 + ["depth"] * 2
    assert table["frame_index"] == [0, 1, 2, 0, 1]
    assert table["timestamp_ns"] == [0, 33_000_000, 100_000_000, 1_000_000, 34_000_000]
    assert table["frame_counter"] == [10, 11, 12, None, None]
    assert table["sensor_timestamp_ns"] == [5, None, 9, None, 7]
    assert table["gap_before"] == [0, 0, 0, 0, 0]  # colour's counters step by one: the device dropped nothing
    assert table["pair_index"] == [0, 1, None, 0, 1]
    assert table["keyframe_index"] == [0, 1, 2, 0, 1]
    assert table["command"] == [None] * 5
    assert (row["start_ns"], row["end_ns"], row["dropped_frames"]) == (0, 100_000_000, 0)


def test_a_gap_in_time_counts_as_dropped_when_there_are_no_counters(tmp_path: Path) -> None:
    frames = [_frame("color", 0, None, None), _frame("color", 33, None, None), _frame("color", 133, None, None)]
    row = EpisodeWriter(_recording(tmp_path, frames), tmp_path / "ep", WriteOptions(codec="png")).write()
    table = pq.read_table(tmp_path / "ep" / "frames.parquet").to_pydict()
    assert table["gap_before"] == [0, 0, 2]  # 100 ms at 30 fps: three periods, two frames missing
    assert row["dropped_frames"] == 2


def test_a_counter_beyond_64_bits_is_a_located_source_error(tmp_path: Path) -> None:
    frames = [_frame("color", 0, 1, None), _frame("color", 33, 2**64, None)]
    with pytest.raises(SourceError, match=r"made\.bag.*color frame 1.*frame counter .* does not fit in 64 bits"):
        EpisodeWriter(_recording(tmp_path, frames), tmp_path / "ep", WriteOptions(codec="png")).write()
