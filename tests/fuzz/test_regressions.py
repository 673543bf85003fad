"""One regression per class of internal error the fuzzing of real fixtures found, each a located one-line error.

Each recipe edits a real fixture at an exact place, found by walking the ROS1 record
structure (:func:`records`), not at a guessed offset; the expected exception type
of the cause is what the third-party library raises there (read from the
traceback that reached users before).
"""

from __future__ import annotations

import struct
import subprocess
import sys
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path

import pytest
from fixture_paths import FIXTURES, LIBREALSENSE_BAG, needs_fixtures
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.typesys import TypesysError
from rosbags.typesys.store import Typestore

from rsdata.annotations.iit_v2c import parse_iit_v2c
from rsdata.annotations.rs_rgbd import parse_rs_rgbd
from rsdata.converters import registry, source
from rsdata.converters.source import hold
from rsdata.errors import SourceError
from rsdata.ingest import ingest
from rsdata.samples.frame_folder import write_frame_folder

ROS_COMM_BAG = FIXTURES / "ros+ros_comm/tools/rosbag_storage/test/test.bag"  # uncompressed: numbers, text
BZ2_BAG = FIXTURES / "cruise-automation+rosbag.js/fixtures/example-bz2.bag"
IIT_V2C_FID = FIXTURES / "TranThanhTuan2509+revised_video2command/subtitle/l30_srt/P03_cam01_P03_cereals.fid"
OP_MSG, OP_HEADER, OP_CHUNK = 2, 3, 5

pytestmark = needs_fixtures


# -- the ROS1 record structure ---------------------------------------------------------------------


def _fields(buf: bytes, start: int, end: int) -> dict[str, tuple[int, int]]:
    """``name -> (start, end)`` of each header field's value."""
    out, pos = {}, start
    while pos < end:
        (n,) = struct.unpack_from("<I", buf, pos)
        name = bytes(buf[pos + 4 : pos + 4 + n]).partition(b"=")[0]
        out[name.decode()] = (pos + 4 + len(name) + 1, pos + 4 + n)
        pos += 4 + n
    return out


def records(buf: bytes, pos: int = 13, end: int | None = None) -> Iterator[tuple[int, dict, int, int]]:
    """``(offset, header fields, data offset, data length)`` of each record from ``pos`` to ``end``."""
    end = len(buf) if end is None else end
    while pos + 4 <= end:
        (hlen,) = struct.unpack_from("<I", buf, pos)
        fields = _fields(buf, pos + 4, pos + 4 + hlen)
        (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
        yield pos, fields, pos + 8 + hlen, dlen
        pos += 8 + hlen + dlen


def _op(buf: bytes, fields: dict) -> int:
    return buf[fields["op"][0]]


def first_chunk(buf: bytes) -> tuple[int, int]:
    """(data offset, data length) of the first chunk record."""
    return next((d, n) for _, f, d, n in records(buf) if _op(buf, f) == OP_CHUNK)


def first_message(buf: bytes, size: int | None = None) -> tuple[dict, int, int]:
    """(header fields, data offset, data length) of the first message record in the first (uncompressed) chunk."""
    start, length = first_chunk(buf)
    return next((f, d, n) for _, f, d, n in records(buf, start, start + length)
                if _op(buf, f) == OP_MSG and (size is None or n == size))


def write(tmp_path: Path, name: str, buf: bytes | bytearray) -> Path:
    path = tmp_path / name
    path.write_bytes(bytes(buf))
    return path


def refused(path: Path, kind: str | None = None) -> SourceError:
    """Open and read ``path`` as ingest does; return the error, which must be one located line."""
    with pytest.raises(SourceError) as info, hold(path):
        recording = registry.open_recording(path, kind=kind)
        for _ in recording.frames():
            pass
    err = info.value
    assert err.path == path and err.where, str(err)
    assert "\n" not in str(err), str(err)
    assert err.__cause__ is not None  # chained: --debug shows the library's own traceback
    return err


# -- bags -------------------------------------------------------------------------------------------


def test_lz4_chunk_error(tmp_path: Path) -> None:
    buf = bytearray(LIBREALSENSE_BAG.read_bytes())
    start, length = first_chunk(buf)
    buf[start + length // 2 : start + length // 2 + 64] = b"\xff" * 64
    err = refused(write(tmp_path, "lz4.bag", buf))
    assert isinstance(err.__cause__, RuntimeError) and "LZ4F_decompress failed" in str(err.__cause__)
    assert err.where == "message 0" and "ROS1 bag is damaged: RuntimeError: LZ4F_decompress failed" in err.message


def test_bz2_chunk_error(tmp_path: Path) -> None:
    buf = bytearray(BZ2_BAG.read_bytes())
    start, length = first_chunk(buf)
    buf[start + length // 2 : start + length // 2 + 64] = b"\xff" * 64
    err = refused(write(tmp_path, "bz2.bag", buf), kind="realsense-ros1")  # turtlesim: read as a user forcing --kind
    assert isinstance(err.__cause__, OSError) and err.where == "message 0"


def test_typesys_parse_error_is_one_line(tmp_path: Path) -> None:
    """A mutated message definition: rosbags' parse error spans many lines (the whole definition)."""
    buf = bytearray(LIBREALSENSE_BAG.read_bytes())
    header = next(f for _, f, _, _ in records(buf) if _op(buf, f) == OP_HEADER)
    index_pos = int.from_bytes(buf[header["index_pos"][0] : header["index_pos"][0] + 8], "little")
    at = buf.find(b"uint32 height", index_pos)
    buf[at : at + 13] = b"uint32 h{ight"
    err = refused(write(tmp_path, "msgdef.bag", buf))
    cause = err.__cause__
    assert "\n" in str(cause)  # what used to reach the terminal
    assert isinstance(cause.__cause__ or cause.__context__, TypesysError)
    assert err.where == "message definitions" and "Could not parse" in err.message


def test_typesys_different_definition(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """rosbags 0.11.9's AnyReader merges definitions into a fresh store, so no file reaches this check today;
    a rosbags that registers into a populated store raises it while opening: it must stay a located line."""
    real_register = Typestore.register

    def register(self: Typestore, typs: dict) -> None:
        if "sensor_msgs/msg/Image" in typs:
            raise TypesysError("Type 'sensor_msgs/msg/Image' is already present with different definition.")
        real_register(self, typs)

    monkeypatch.setattr(Typestore, "register", register)
    monkeypatch.setattr(source, "_TYPESTORES", OrderedDict())  # no typestore built by an earlier test is reused
    err = refused(LIBREALSENSE_BAG)
    cause = err.__cause__  # rosbags' AnyReaderError, raised from the TypesysError
    assert isinstance(cause.__cause__ or cause.__context__, TypesysError) and err.where == "message definitions"
    assert "already present with different definition" in err.message


def test_serde_size_mismatch(tmp_path: Path) -> None:
    buf = bytearray(ROS_COMM_BAG.read_bytes())
    at = buf.find(b"\x08\x00\x00\x00Test Bag")  # the std_msgs/String "Test Bag": its length field says 4
    buf[at] = 4
    err = refused(write(tmp_path, "serde.bag", buf), kind="realsense-ros1")
    assert err.where == "text message 0" and "size mismatch for 'std_msgs/msg/String'" in err.message


def test_short_message_record_is_located(tmp_path: Path) -> None:
    """rosbags' index reader handed the 1-byte record to the deserialiser (a struct.error); the chunk walk that
    reads each chunk once finds the record lengths no longer add up, at the same message."""
    buf = bytearray(ROS_COMM_BAG.read_bytes())
    _, data, _ = first_message(buf, size=4)  # a std_msgs/Int32
    buf[data - 4 : data] = (1).to_bytes(4, "little")  # its record now says 1 byte
    err = refused(write(tmp_path, "struct.bag", buf), kind="realsense-ros1")
    assert err.where == "message 0" and "runs past its end" in err.message and "chunk at byte 4117" in err.message


def test_bare_assertion_in_the_index(tmp_path: Path) -> None:
    buf = bytearray(LIBREALSENSE_BAG.read_bytes())
    start, length = first_chunk(buf)
    assert buf[start + length : start + length + 4] == (47).to_bytes(4, "little")  # the index data header rosbags asserts
    buf[start + length : start + length + 4] = (48).to_bytes(4, "little")
    err = refused(write(tmp_path, "assert.bag", buf))
    assert type(err.__cause__) is AssertionError and err.where == "index"
    assert err.message == "cannot read ROS1 bag: AssertionError"


def test_key_error_129_unknown_connection(tmp_path: Path) -> None:
    buf = bytearray(ROS_COMM_BAG.read_bytes())
    fields, _, _ = first_message(buf)
    start, end = fields["conn"]
    buf[start:end] = (129).to_bytes(4, "little")
    err = refused(write(tmp_path, "conn.bag", buf), kind="realsense-ros1")
    assert err.where == "message 0" and "names connection 129, which the bag does not list" in err.message


def test_message_moved_to_another_connection_is_located(tmp_path: Path) -> None:
    """A message record naming another listed connection no longer matches the chunk's index counts."""
    buf = bytearray(ROS_COMM_BAG.read_bytes())
    fields, _, _ = first_message(buf)
    start, end = fields["conn"]
    conn = int.from_bytes(buf[start:end], "little")
    with Ros1Reader(ROS_COMM_BAG) as bag:  # rosbags lists the connections
        others = sorted({c.id for c in bag.connections} - {conn})
    if not others:
        pytest.skip("the bag's first chunk lists one connection")
    buf[start:end] = others[0].to_bytes(4, "little")
    err = refused(write(tmp_path, "moved.bag", buf), kind="realsense-ros1")
    assert "its index says" in err.message and "chunk at byte" in err.message


def test_huge_length_field_is_not_read(tmp_path: Path) -> None:
    """A uint32 data length of 0xFFFFFFFF in the first chunk: a short read, never a 4 GiB allocation."""
    buf = bytearray(LIBREALSENSE_BAG.read_bytes())
    start, _ = first_chunk(buf)
    buf[start - 4 : start] = (0xFFFFFFFF).to_bytes(4, "little")
    import resource

    limit = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, limit[1]))  # 3 GiB: a 4 GiB read() would fail with MemoryError
    try:
        err = refused(write(tmp_path, "len.bag", buf))
    finally:
        resource.setrlimit(resource.RLIMIT_AS, limit)
    assert not isinstance(err.__cause__, MemoryError), str(err)


# -- sources that are not regular files ------------------------------------------------------------


def test_dev_zero_is_refused_at_once(tmp_path: Path) -> None:
    link = tmp_path / "zero.bag"
    link.symlink_to("/dev/zero")
    with pytest.raises(SourceError, match=r"not a regular file or folder but a character device \(a symlink to /dev/zero\)"):
        registry.open_recording(link)
    report = ingest([link], tmp_path / "ds")  # before: rosbags read /dev/zero forever during detection
    assert [r.status for r in report.results] == ["failed"] and "character device" in report.results[0].message


def test_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "log.json"
    import os

    os.mkfifo(fifo)
    with pytest.raises(SourceError, match="but a FIFO"):
        registry.open_recording(fifo, kind="wam_log")
    report = ingest([fifo], tmp_path / "ds")
    assert [r.status for r in report.results] == ["failed"] and "FIFO" in report.results[0].message


# -- label ranges of 10**23 ------------------------------------------------------------------------

HUGE = "100000000000000000000000"


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rsdata", *args], capture_output=True, text=True, timeout=300)


def test_iit_v2c_huge_range_is_a_finding_not_an_overflow(tmp_path: Path) -> None:
    lines = IIT_V2C_FID.read_text().splitlines()
    lines[1] = f"0 {HUGE}"  # the first clip's range line
    path = tmp_path / IIT_V2C_FID.name
    path.write_text("\n".join(lines) + "\n")
    [finding] = [f for f in parse_iit_v2c(path).findings if f.check == "bad-range"]
    assert finding.line == 2 and "beyond the largest frame number" in finding.message
    validate = _cli("validate", str(path))
    assert validate.returncode == 1 and f"{path.name}:2" in validate.stdout + validate.stderr
    assert "OverflowError" not in validate.stdout + validate.stderr


def test_rs_rgbd_huge_range_is_the_same_finding_for_validate_and_annotate(tmp_path: Path) -> None:
    """Validate and annotate read the file with one parser: both name line 1; annotate never overflows."""
    folder = write_frame_folder(tmp_path / "raw", frames=4, width=64, height=48)
    video = next(p for p in folder.rglob("semantics")).parent
    report = ingest([video], tmp_path / "ds")
    assert [r.status for r in report.results] == ["ingested"], report.results
    labels = tmp_path / "labels" / "command.txt"
    labels.parent.mkdir()
    labels.write_text(f"0, {HUGE}\nwam grasp plastic_bottle\n\n")
    [finding] = [f for f in parse_rs_rgbd(labels).findings if f.check == "bad-range"]
    assert finding.line == 1 and "beyond the largest frame number" in finding.message
    validate = _cli("validate", str(labels))
    annotate = _cli("annotate", str(tmp_path / "ds"), str(labels), "--episode", report.results[0].episode)
    for run in (validate, annotate):
        out = run.stdout + run.stderr
        assert run.returncode != 0 and "OverflowError" not in out and "Traceback" not in out, out
        assert "beyond the largest frame number" in out, out
