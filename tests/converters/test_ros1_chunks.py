"""The once-per-chunk ROS1 reader yields what rosbags' own ``Reader.messages`` yields, in its order.

Oracle: rosbags reading the same bag (real third-party bags and librealsense-layout bags with
chunks that split a frame's image from its metadata); the chunk walk only reads each chunk once.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fixture_paths import FIXTURES, needs_fixtures
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Reader

from rsdata.converters import ros1_chunks
from rsdata.converters.source import SourceFile
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag

REAL_BAGS = [
    "IntelRealSense+librealsense/unit-tests/resources/single_depth_color_640x480.bag",
    "huggingface+lerobot/tests/artifacts/cameras/test_rs.bag",
    "cruise-automation+rosbag.js/fixtures/example-lz4.bag",
    "cruise-automation+rosbag.js/fixtures/example-bz2.bag",
    "cruise-automation+rosbag.js/fixtures/example.bag",
    "ros+ros_comm/tools/rosbag_storage/test/test.bag",
    "OSUrobotics+barrett_wam_grasp_capture_host/grasp_manager/data/CD_middle/1/cd_middel_1_1.bag",
]


def rosbags_messages(bag: Path, topics: set[str] | None = None) -> list[tuple[str, int, bytes]]:
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages(connections=conns)]


def chunk_messages(bag: Path | SourceFile, topics: set[str] | None = None) -> tuple[list[tuple[str, int, bytes]], int]:
    """The chunk walk's messages and how many chunks it decompressed."""
    with AnyReader([bag]) as reader:  # type: ignore[list-item]
        ros1 = ros1_chunks.chunked_reader(reader)
        assert ros1 is not None
        calls = 0
        for pos, chunk in list(ros1.chunks.items()):
            def counted(data: bytes, inner=chunk.decompressor) -> bytes:
                nonlocal calls
                calls += 1
                return inner(data)
            ros1.chunks[pos] = chunk._replace(decompressor=counted)
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        return [(c.topic, t, bytes(raw)) for c, t, raw in ros1_chunks.messages(ros1, conns)], calls


def distinct_chunks(bag: Path, topics: set[str] | None = None) -> int:
    with Reader(bag) as reader:
        ids = {c.id for c in reader.connections if topics is None or c.topic in topics}
        return sum(1 for i in reader.chunk_infos if ids & set(i.connection_counts))


@needs_fixtures
@pytest.mark.parametrize("name", REAL_BAGS, ids=lambda n: Path(n).name)
def test_real_bags_read_as_rosbags_reads_them(name: str) -> None:
    bag = FIXTURES / name
    got, calls = chunk_messages(bag)
    assert got == rosbags_messages(bag)
    assert calls == distinct_chunks(bag)


@pytest.mark.parametrize("compression", ["lz4", "bz2", "none"])
def test_a_librealsense_layout_bag_is_decompressed_once_a_chunk(tmp_path: Path, compression: str) -> None:
    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=12, compression=compression, imu=True))
    got, calls = chunk_messages(bag)
    assert got == rosbags_messages(bag)  # same messages, same order (ties in connection order)
    assert calls == distinct_chunks(bag)
    with Reader(bag) as reader:
        assert len(reader.chunk_infos) > 3  # frames span chunks: the case rosbags decompresses again


def test_a_subset_of_topics_reads_only_their_chunks_through_the_shared_file(tmp_path: Path) -> None:
    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=12, imu=True))
    with Reader(bag) as reader:
        topics = {c.topic for c in reader.connections if c.topic.endswith("/image/metadata")}
    got, calls = chunk_messages(SourceFile(bag), topics)
    assert got == rosbags_messages(bag, topics)
    assert calls == distinct_chunks(bag, topics)


def test_reading_through_the_source_file_hashes_it_on_the_way(tmp_path: Path) -> None:
    import hashlib

    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=12, imu=True))
    source = SourceFile(bag)
    chunk_messages(source)
    assert source._hashed > 0.9 * bag.stat().st_size  # the chunk reads carried the hash most of the way
    assert source.sha256() == hashlib.sha256(bag.read_bytes()).hexdigest()


def test_opening_a_recording_and_reading_its_frames_decompresses_each_chunk_once(tmp_path: Path) -> None:
    """Opening reads the first chunks (static topics, each stream's first metadata); the frame pass reuses them."""
    from rsdata.converters import registry
    from rsdata.converters.source import hold

    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=12, compression="lz4", imu=True))
    calls: dict[int, int] = {}
    with hold(bag) as held:
        assert held is not None
        ros1 = ros1_chunks.chunked_reader(held.reader())
        assert ros1 is not None
        for pos, chunk in list(ros1.chunks.items()):
            def counted(data: bytes, inner=chunk.decompressor, pos=pos) -> bytes:
                calls[pos] = calls.get(pos, 0) + 1
                return inner(data)
            ros1.chunks[pos] = chunk._replace(decompressor=counted)
        recording = registry.open_recording(bag)
        assert calls  # opening read some chunks already
        frames = list(recording.frames())
        chunks = list(ros1.chunks)
    assert len(frames) == 24
    assert calls == dict.fromkeys(chunks, 1)


def lean_and_rosbags_tables(bag: Path) -> tuple[tuple[list, dict], tuple[list, dict]]:
    with ros1_chunks.LeanIndexReader(bag) as lean, Reader(bag) as plain:
        return (list(lean.chunk_infos), dict(lean.chunks)), (list(plain.chunk_infos), dict(plain.chunks))


@needs_fixtures
@pytest.mark.parametrize("name", REAL_BAGS, ids=lambda n: Path(n).name)
def test_the_flat_chunk_tables_hold_what_rosbags_reads_from_real_bags(name: str) -> None:
    lean, plain = lean_and_rosbags_tables(FIXTURES / name)
    assert lean == plain


def test_the_flat_chunk_tables_hold_what_rosbags_reads(tmp_path: Path) -> None:
    bag = write_realsense_bag(tmp_path / "rs.bag", BagSpec(frames=12, compression="bz2", imu=True))
    (infos, chunks), plain = lean_and_rosbags_tables(bag)
    assert (infos, chunks) == plain
    with ros1_chunks.LeanIndexReader(bag) as lean:
        assert lean.chunk_infos[-1] == infos[-1] and lean.chunk_infos[1:3] == infos[1:3]
        assert (lean.start_time, lean.end_time) == (min(i.start_time for i in infos), max(i.end_time for i in infos))
        with pytest.raises(IndexError):
            lean.chunk_infos[len(infos)]
        with pytest.raises(KeyError):
            lean.chunks[infos[0].pos + 1]


def test_a_bags_index_costs_under_a_fifth_of_rosbags_memory_while_it_opens_and_after(tmp_path: Path) -> None:
    """tracemalloc's peak while opening and what stays open, against rosbags' own Reader on the same bag."""
    import tracemalloc

    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store, bag = get_typestore(Stores.ROS1_NOETIC), tmp_path / "many-chunks.bag"
    String = store.types["std_msgs/msg/String"]
    with Writer(bag) as writer:
        writer.chunk_threshold = 2048  # ~20 messages a chunk: hundreds of chunks
        conns = [writer.add_connection(t, String.__msgtype__, typestore=store) for t in ("/a", "/b", "/c")]
        for i in range(6000):
            writer.write(conns[i % 3], i * 10**6, store.serialize_ros1(String(data=f"message {i:06d} " * 6), String.__msgtype__))

    def cost(reader_class: type) -> tuple[int, int, int]:
        tracemalloc.start()
        try:
            reader = reader_class(bag)
            reader.open()
            live, peak = tracemalloc.get_traced_memory()
            chunks = len(reader.chunk_infos)
            reader.close()
        finally:
            tracemalloc.stop()
        return live, peak, chunks

    lean_live, lean_peak, chunks = cost(ros1_chunks.LeanIndexReader)
    plain_live, plain_peak, plain_chunks = cost(Reader)
    assert chunks == plain_chunks > 200
    # rosbags' Reader also keeps the per-message index (~140 B a message); its chunk tables alone are ~700 B a chunk
    assert plain_live > 700 * chunks
    assert lean_live < 200 * chunks  # everything the open reader keeps, its connections too (measured: ~130)
    assert lean_peak < plain_peak / 5  # no list of tuples while it opens either (measured: a twentieth)
