"""Dataset-integrity checks of `rsdata validate`: each kind of damage gives its finding, never a traceback."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from rsdata.annotations.records import Finding
from rsdata.converters.joint_attach import attach_joints
from rsdata.dataset import Dataset
from rsdata.format.commit import make_temp_dir
from rsdata.ingest import ingest
from rsdata.samples.realsense_bag import START_WALL_MS, BagSpec, write_realsense_bag
from rsdata.samples.wam_log import write_wam_json
from rsdata.validate.integrity import (
    CLEANUP,
    FOREIGN,
    check_integrity,
    check_manifest,
    check_mcap,
    check_row_counts,
)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset with colour, depth, IMU and an attached arm log (built once, copied per test)."""
    tmp = tmp_path_factory.mktemp("integrity")
    bag = write_realsense_bag(tmp / "a.bag", BagSpec(frames=12, width=64, height=48, imu=True))
    ingest([bag], tmp / "ds")
    attach_joints(tmp / "ds", "a", write_wam_json(tmp / "a_arm.json", n=100, start_s=START_WALL_MS / 1000))
    return tmp / "ds"


@pytest.fixture
def ds(built: Path, tmp_path: Path) -> Path:
    shutil.copytree(built, tmp_path / "ds")
    return tmp_path / "ds"


def episode_dir(ds: Path) -> Path:
    return ds / Dataset(ds).episode("a").entry.dir


def mcap_of(ds: Path) -> Path:
    return episode_dir(ds) / "streams.mcap"


def summary(path: Path):
    with path.open("rb") as handle:
        return make_reader(handle).get_summary()


def summary_record(path: Path, opcode: int) -> int:
    """Byte offset of the first summary record with ``opcode`` (walked from the Footer)."""
    data = path.read_bytes()
    pos = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)[0]
    while data[pos] != opcode:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    return pos


def patch(path: Path, offset: int, new: bytes) -> None:
    data = bytearray(path.read_bytes())
    data[offset : offset + len(new)] = new
    path.write_bytes(bytes(data))


def only(findings: list[Finding], check: str) -> list[Finding]:
    return [f for f in findings if f.check == check]


def test_a_clean_dataset_gives_no_findings(ds: Path) -> None:
    d = Dataset(ds)
    assert d.episode("a").info["joint_samples"] == 100
    assert d.episode("a").info["imu_samples"] > 0
    assert check_integrity(d) == []


def test_a_flipped_byte_inside_a_chunk_is_reported_at_that_chunk(ds: Path) -> None:
    path = mcap_of(ds)
    chunk = summary(path).chunk_indexes[0]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    patch(path, middle, bytes([path.read_bytes()[middle] ^ 0xFF]))
    findings = [f for f in check_mcap(Dataset(ds)) if f.check in ("mcap-chunk-crc", "mcap-chunk")]
    assert findings, check_mcap(Dataset(ds))
    f = findings[0]
    assert (f.severity, f.file, f.line, f.episode) == ("error", str(path), None, "a")
    assert f"byte {chunk.chunk_start_offset}:" in f.message
    assert "rsdata ingest" in f.hint and "--force" in f.hint


def test_a_wrong_chunk_crc_is_a_crc_finding(ds: Path) -> None:
    path = mcap_of(ds)
    start = summary(path).chunk_indexes[0].chunk_start_offset
    crc_at = start + 9 + 24  # opcode, length, start/end time, uncompressed size
    crc = struct.unpack_from("<I", path.read_bytes(), crc_at)[0]
    patch(path, crc_at, struct.pack("<I", crc ^ 1))
    (f,) = only(check_mcap(Dataset(ds)), "mcap-chunk-crc")
    assert f.message.startswith(f"byte {start}: chunk CRC {crc ^ 1:#010x}")


def test_a_truncated_mcap_misses_its_footer_and_magic(ds: Path) -> None:
    path = mcap_of(ds)
    size = path.stat().st_size
    path.write_bytes(path.read_bytes()[: size - 100])
    findings = check_mcap(Dataset(ds))
    (magic,) = only(findings, "mcap-magic")
    assert f"byte {size - 108}:" in magic.message and "truncated" in magic.message
    assert only(findings, "mcap-footer") or only(findings, "mcap-record")
    assert all(f.severity == "error" and f.file == str(path) for f in findings)
    assert only(check_row_counts(Dataset(ds)), "row-count")  # no summary to count from: said, not raised


def test_a_file_that_is_not_an_mcap_fails_at_byte_0(ds: Path) -> None:
    path = mcap_of(ds)
    patch(path, 0, b"GARBAGE!")
    (f,) = check_mcap(Dataset(ds))
    assert (f.check, f.message[:7]) == ("mcap-magic", "byte 0:")


def test_patched_statistics_disagree_with_the_messages_read(ds: Path) -> None:
    path = mcap_of(ds)
    data = path.read_bytes()
    stats_at = summary_record(path, 0x0B)
    count = struct.unpack_from("<Q", data, stats_at + 9)[0]
    patch(path, stats_at + 9, struct.pack("<Q", count + 5))
    findings = check_mcap(Dataset(ds))
    (stats,) = only(findings, "mcap-statistics")
    assert stats.message == f"byte {stats_at}: message_count {count + 5}, the file holds {count} messages"
    assert only(findings, "mcap-summary-crc")  # the summary CRC covers the statistics


def test_a_chunk_index_pointing_elsewhere_is_reported(ds: Path) -> None:
    path = mcap_of(ds)
    s = summary(path)
    index_at = summary_record(path, 0x08)
    start = s.chunk_indexes[0].chunk_start_offset
    patch(path, index_at + 9 + 16, struct.pack("<Q", start + 1))  # chunk_start_offset after the two times
    wrong, unindexed = only(check_mcap(Dataset(ds)), "mcap-chunk-index")
    assert wrong.message.startswith(f"byte {index_at}: points at byte {start + 1}")
    assert unindexed.message == f"byte {start}: chunk missing from the summary's chunk index"


def test_a_message_index_pointing_at_no_message_is_reported(ds: Path) -> None:
    path = mcap_of(ds)
    chunk = summary(path).chunk_indexes[0]
    channel, index_at = next(iter(chunk.message_index_offsets.items()))
    patch(path, index_at + 9 + 2 + 4 + 8, struct.pack("<Q", 3))  # first entry's offset
    (f,) = only(check_mcap(Dataset(ds)), "mcap-message-index")
    assert f.message.startswith(f"byte {index_at}:") and f"channel {channel}" in f.message


def test_a_schema_that_is_not_foxglove_is_reported(ds: Path) -> None:
    path = mcap_of(ds)
    data = path.read_bytes()
    name = b"foxglove.RawImage"
    at = data.rfind(struct.pack("<I", len(name)) + name)  # the summary's copy (the chunk's is compressed)
    patch(path, at + 4, b"acme")
    findings = only(check_mcap(Dataset(ds)), "mcap-schema")
    assert any("differs from its first definition" in f.message for f in findings)
    assert any("'acmelove.RawImage'" in f.message for f in findings)
    assert all(f.message.startswith(f"byte {at - 2 - 9}:") for f in findings)  # schema id, then the record header


def rewrite(path: Path, keep) -> None:
    table = pq.read_table(path)
    rows = [r for i, r in enumerate(table.to_pylist()) if keep(i, r)]
    pq.write_table(pa.Table.from_pylist(rows, schema=table.schema), path)


def test_a_deleted_frame_row_breaks_the_row_counts(ds: Path) -> None:
    frames = episode_dir(ds) / "frames.parquet"
    rewrite(frames, lambda _i, r: not (r["stream"] == "color" and r["frame_index"] == 5))
    findings = check_row_counts(Dataset(ds))
    (count,) = only(findings, "row-count")
    assert (count.file, count.severity) == (str(frames), "error")
    assert count.message == "stream color: 11 rows, 12 messages on /color/image"
    (index,) = only(findings, "frame-index")
    assert index.frame == 5
    (row,) = only(findings, "episode-row")
    assert row.message == "color_frames is 12, the tables hold 11"
    assert only(check_manifest(Dataset(ds)), "manifest-size") or only(check_manifest(Dataset(ds)), "manifest-sha256")


def test_decreasing_timestamps_are_reported(ds: Path) -> None:
    frames = episode_dir(ds) / "frames.parquet"
    table = pq.read_table(frames).to_pylist()
    depth = [i for i, r in enumerate(table) if r["stream"] == "depth"]
    table[depth[3]]["timestamp_ns"], table[depth[4]]["timestamp_ns"] = table[depth[4]]["timestamp_ns"], \
        table[depth[3]]["timestamp_ns"]
    pq.write_table(pa.Table.from_pylist(table, schema=pq.read_schema(frames)), frames)
    (f,) = check_row_counts(Dataset(ds))
    assert (f.check, f.frame) == ("timestamp-order", 4)


@pytest.mark.parametrize("table, topic", [("joints", "/joints"), ("imu", "/imu/gyro")])
def test_deleted_joint_and_imu_rows_break_the_row_counts(ds: Path, table: str, topic: str) -> None:
    path = episode_dir(ds) / f"{table}.parquet"
    rewrite(path, lambda i, r: i != len(pq.read_table(path)) - 1)
    findings = check_row_counts(Dataset(ds))
    (count,) = only(findings, "row-count")
    assert count.file == str(path) and count.message.endswith(f"messages on {topic}")
    assert only(findings, "episode-row")


def test_imu_rows_are_counted_across_row_groups(ds: Path) -> None:
    """The imu table is counted a batch at a time: rows in many small row groups count as one table."""
    path = episode_dir(ds) / "imu.parquet"
    table = pq.read_table(path)
    pq.write_table(table, path, row_group_size=7)
    assert pq.ParquetFile(path).metadata.num_row_groups > 3
    assert only(check_row_counts(Dataset(ds)), "row-count") == []
    pq.write_table(pa.concat_tables([table, table.slice(0, 1)]), path, row_group_size=7)  # one row too many
    (count,) = only(check_row_counts(Dataset(ds)), "row-count")
    sensor = table.column("sensor")[0].as_py()
    assert count.message.startswith(f"{pc.sum(pc.equal(table.column('sensor'), sensor)).as_py() + 1} {sensor} rows")


def test_an_imu_table_without_its_sensor_column_does_not_read(ds: Path) -> None:
    path = episode_dir(ds) / "imu.parquet"
    pq.write_table(pq.read_table(path).drop_columns(["sensor"]), path)
    (count,) = only(check_row_counts(Dataset(ds)), "row-count")
    assert count.file == str(path) and count.message.startswith("table does not read: no column 'sensor'")


def test_statistics_that_disagree_with_the_frames_table_are_a_row_count_finding(ds: Path) -> None:
    path = mcap_of(ds)
    s = summary(path)
    color = next(c for c in s.channels.values() if c.topic == "/color/image")
    stats_at = summary_record(path, 0x0B)
    data = path.read_bytes()
    counts_at = stats_at + 9 + 8 + 2 + 4 * 4 + 8 + 8 + 4  # the map follows the fixed fields and its length
    while struct.unpack_from("<H", data, counts_at)[0] != color.id:
        counts_at += 10
    patch(path, counts_at + 2, struct.pack("<Q", 13))
    (f,) = check_row_counts(Dataset(ds))
    assert f.message == "stream color: 12 rows, 13 messages on /color/image"


def test_manifest_finds_modified_missing_and_resized_files(ds: Path) -> None:
    folder = episode_dir(ds)
    patch(folder / "streams.mcap", 20, bytes([(folder / "streams.mcap").read_bytes()[20] ^ 1]))
    (folder / "imu.parquet").unlink()
    with (folder / "joints.parquet").open("ab") as handle:
        handle.write(b"x")
    findings = {f.check: f for f in check_manifest(Dataset(ds))}
    assert set(findings) == {"manifest-sha256", "manifest-missing", "manifest-size"}
    assert findings["manifest-sha256"].file == str(folder / "streams.mcap")
    assert findings["manifest-missing"].file == str(folder / "imu.parquet")
    assert all(f.severity == "error" and f.episode == "a" for f in findings.values())


def test_leftovers_are_warnings(ds: Path) -> None:
    (ds / "episodes" / ".tmp-x").mkdir()
    (ds / "episodes" / "old.r1").mkdir()
    ours = make_temp_dir(ds, "a")  # an interrupted write of rsdata's own
    (episode_dir(ds) / "notes.txt").write_text("hello")
    findings = check_integrity(Dataset(ds))
    assert {(f.check, Path(f.file).name) for f in findings} == {
        ("leftover", ".tmp-x"), ("leftover", "old.r1"), ("leftover", ours.name), ("manifest-unlisted", "notes.txt")}
    assert all(f.severity == "warning" and f.hint for f in findings)
    hints = {Path(f.file).name: f.hint for f in findings if f.check == "leftover"}
    # only what rsdata made is cleaned up by the next ingest; the rest it never deletes
    assert hints == {ours.name: CLEANUP, ".tmp-x": FOREIGN, "old.r1": FOREIGN}


def test_damage_anywhere_never_raises(ds: Path) -> None:
    path = mcap_of(ds)
    clean = path.read_bytes()
    d = Dataset(ds)
    for offset in range(0, len(clean), max(1, len(clean) // 150)):
        damaged = bytearray(clean)
        damaged[offset] ^= 0x5A
        path.write_bytes(bytes(damaged))
        assert check_mcap(d) and check_row_counts(d) is not None
        path.write_bytes(clean[:offset])
        assert check_mcap(d) and check_row_counts(d) is not None


def test_a_labelled_video_dataset_is_clean(tmp_path: Path) -> None:
    from rsdata.annotations.annotate import annotate
    from rsdata.samples.frame_folder import write_frame_folder

    video = "wam_water_plasticbottle1_glasscup3"
    ingest([write_frame_folder(tmp_path / "src", video=video, frames=12, width=32, height=24, semantics=False)],
           tmp_path / "ds")
    labels = tmp_path / "labels" / video / "semantics" / "command.txt"
    labels.parent.mkdir(parents=True)
    labels.write_text("0, 5\nwam grasp plastic_bottle\n6, 11\nwam pour water\n")
    annotate(tmp_path / "ds", [labels], episode=video)
    d = Dataset(tmp_path / "ds")
    assert "segments.parquet" in d.episode(0).entry.files
    assert check_integrity(d) == []
