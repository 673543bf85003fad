"""Dataset-integrity checks of ``rsdata validate``: manifest, MCAP structure, table row counts.

Done in Python because the ``mcap`` CLI (``mcap doctor``) is not available here. Every
check returns :class:`~rsdata.annotations.records.Finding` records and never raises on
a damaged file: corruption is an ``error``, leftovers are a ``warning``. MCAP findings
name the file and the byte offset of the record at fault ("byte N"; ``line`` is None).
"""

from __future__ import annotations

import os
import shlex
import struct
import zlib
from array import array
from bisect import bisect_left
from collections import Counter
from io import BytesIO
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Schema,
    Statistics,
)

from rsdata.annotations.records import ERROR, WARNING, Finding
from rsdata.dataset import Dataset
from rsdata.errors import DatasetError, UnsafeDatasetError
from rsdata.format.commit import made_by_rsdata
from rsdata.format.layout import EPISODES, MANIFEST, MCAP, TABLE_FILES, TMP_PREFIX
from rsdata.format.manifest import EpisodeEntry, sha256_file

MAGIC = b"\x89MCAP0\r\n"
CLEANUP = "re-run rsdata ingest to clean up"
FOREIGN = "move it out of the episodes/ folder"
_DAMAGE = (McapError, struct.error, ValueError, KeyError, IndexError, UnicodeDecodeError, zstandard.ZstdError)
_READ: dict[int, Any] = {
    Opcode.HEADER: Header.read, Opcode.FOOTER: Footer.read, Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read, Opcode.CHUNK: Chunk.read, Opcode.MESSAGE_INDEX: MessageIndex.read,
    Opcode.CHUNK_INDEX: ChunkIndex.read, Opcode.STATISTICS: Statistics.read, Opcode.DATA_END: DataEnd.read,
}


def _reingest(dataset: Dataset, entry: EpisodeEntry) -> str:
    src, out = shlex.quote(entry.source), shlex.quote(str(dataset.path))
    return f"re-ingest the source: rsdata ingest {src} --out {out} --force"


def check_integrity(dataset: Dataset) -> list[Finding]:
    """All integrity checks: manifest, MCAP structure and row counts."""
    return check_manifest(dataset) + check_mcap(dataset) + check_row_counts(dataset)


def check_manifest(dataset: Dataset) -> list[Finding]:
    """Listed files exist with the manifest's size and sha256; no unlisted files or leftover folders."""
    out: list[Finding] = []
    for entry in dataset.manifest.episodes:
        folder, hint = dataset.path / entry.dir, _reingest(dataset, entry)
        for name, meta in entry.files.items():
            f, problem = folder / name, ""
            if not f.is_file():
                check, problem = "manifest-missing", "listed in the manifest but missing"
            elif (size := f.stat().st_size) != meta.bytes:
                check, problem = "manifest-size", f"{size} bytes, the manifest says {meta.bytes}"
            elif sha256_file(f) != meta.sha256:
                check, problem = "manifest-sha256", "content does not match the manifest's sha256"
            if problem:
                out.append(Finding(ERROR, check, problem, str(f), None, entry.id, hint=hint))
        for f in sorted(folder.rglob("*")) if folder.is_dir() else ():
            if f.is_file() and f.relative_to(folder).as_posix() not in entry.files:
                msg = "file in an episode folder but not listed in the manifest"
                out.append(Finding(WARNING, "manifest-unlisted", msg, str(f), None, entry.id, hint=CLEANUP))
    listed = {entry.dir for entry in dataset.manifest.episodes}
    root = dataset.path / EPISODES
    for child in sorted(root.iterdir()) if root.is_dir() and not root.is_symlink() else ():
        if f"{EPISODES}/{child.name}" not in listed:
            if made_by_rsdata(child):
                tmp = child.name.startswith(TMP_PREFIX)
                msg = "unfinished episode folder (an interrupted write)" if tmp else "superseded revision not yet deleted"
                out.append(Finding(WARNING, "leftover", msg, str(child), None, hint=CLEANUP))
            else:
                msg = "not listed in the manifest and not made by rsdata (rsdata never deletes it)"
                out.append(Finding(WARNING, "leftover", msg, str(child), None, hint=FOREIGN))
    return out


def unusable_manifest(dataset: Path, exc: DatasetError) -> Finding:
    """A manifest rsdata refuses, as one finding: ``manifest-unsafe`` (it points outside) or ``manifest-invalid``."""
    unsafe = isinstance(exc, UnsafeDatasetError)
    hint = ("do not use this dataset as it is: a path it names leads outside its folder" if unsafe
            else "restore manifest.json from a copy, or re-ingest the sources into a new dataset")
    return Finding(ERROR, "manifest-unsafe" if unsafe else "manifest-invalid", exc.message,
                   str(exc.path or dataset / MANIFEST), None, hint=hint)


def _decode(op: int, body: bytes) -> Any:
    """One record from its body (``None`` for kinds the checks do not look into)."""
    stream = ReadDataStream(BytesIO(body))
    if op == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    return _READ[op](stream) if op in _READ else None


def _records(data: bytes, start: int) -> Any:
    """``(offset, opcode, end, record or exception)`` of each record in ``data`` (one chunk's records)."""
    pos = start
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        end = pos + 9 + length
        if end > len(data):
            yield pos, op, end, EOFError(f"record runs past the end ({len(data)} bytes)")
            return
        try:
            rec = _decode(op, data[pos + 9 : end])
        except _DAMAGE as exc:
            rec = exc
        yield pos, op, end, rec
        pos = end


class _Stream:
    """An MCAP file read front to back, one record at a time, with the CRC of the bytes read so far.

    Only one record's body is in memory at a time (a Chunk's, at most what the writer
    put in one chunk); bodies the checks do not decode are read in blocks and dropped.
    """

    BLOCK = 1 << 20

    def __init__(self, handle: BinaryIO, size: int) -> None:
        self.handle, self.size, self.pos, self.crc = handle, size, 0, 0

    def read(self, n: int) -> bytes:
        data = self.handle.read(n)
        self.crc = zlib.crc32(data, self.crc)
        self.pos += len(data)
        return data

    def skip(self, n: int) -> None:
        while n > 0 and (block := self.read(min(n, self.BLOCK))):
            n -= len(block)

    def records(self) -> Any:
        """``(offset, opcode, end, record or exception, crc of the bytes before it)``; stops where a record overruns."""
        while self.pos + 9 <= self.size:
            pos, crc_before = self.pos, self.crc
            head = self.read(9)
            op, length = head[0], struct.unpack_from("<Q", head, 1)[0]
            end = pos + 9 + length
            if end > self.size:
                yield pos, op, end, EOFError(f"record runs past the end ({self.size} bytes)"), crc_before
                return
            if op != Opcode.MESSAGE and op not in _READ:
                self.skip(length)
                yield pos, op, end, None, crc_before
                continue
            try:
                rec = _decode(op, self.read(length))
            except _DAMAGE as exc:
                rec = exc
            yield pos, op, end, rec, crc_before

    def crc_of(self, start: int, stop: int) -> int:
        """CRC32 of the bytes ``start..stop`` (read again in blocks; the position is kept)."""
        here, crc = self.handle.tell(), 0
        self.handle.seek(start)
        while start < stop and (block := self.handle.read(min(stop - start, self.BLOCK))):
            crc, start = zlib.crc32(block, crc), start + len(block)
        self.handle.seek(here)
        return crc

    def bytes_at(self, start: int, n: int) -> bytes:
        here = self.handle.tell()
        self.handle.seek(start)
        data = self.handle.read(n)
        self.handle.seek(here)
        return data


class _Scan:
    """One pass over an MCAP file's records, like ``mcap doctor``; problems become findings.

    The file is streamed (see :class:`_Stream`): what is kept per chunk is its times,
    lengths and, for the chunk just read, its messages' (channel, log time) by offset.
    Chunks and message indexes are kept as flat arrays in file order (about 60 bytes a
    chunk, looked up by bisection) and each summary ChunkIndex is checked as it is
    read, not kept, so memory barely grows with the episode's length.
    """

    def __init__(self, path: Path, episode: str, hint: str) -> None:
        self.path, self.episode, self.hint = path, episode, hint
        self.findings: list[Finding] = []
        self.defs: dict[tuple[type, int], tuple[int, Any]] = {}  # (Schema|Channel, id) -> first (offset, record)
        self.counts: Counter[int] = Counter()  # messages actually read, per channel
        self.chunks = _Chunks()
        self.inner: tuple[int, dict[int, tuple[int, int]]] = (-1, {})  # last chunk: offset, {at: (channel, time)}
        self.message_indexes = (array("q"), array("q"))  # offsets (ascending), channel ids
        self.stats: tuple[int, Statistics] | None = None
        self.data_end: int | None = None  # offset just past DataEnd

    def add(self, check: str, offset: int, message: str) -> None:
        msg = f"byte {offset}: {message}"
        self.findings.append(Finding(ERROR, check, msg, str(self.path), None, self.episode, hint=self.hint))

    def run(self) -> list[Finding]:
        try:
            handle = self.path.open("rb")
        except OSError as exc:
            self.add("mcap-unreadable", 0, f"cannot be read: {exc.strerror or exc}")
            return self.findings
        with handle:
            try:
                data = _Stream(handle, os.fstat(handle.fileno()).st_size)
                footer = self.walk(data)
                if footer is not None:
                    self.cross_check(data, *footer)
            except OSError as exc:
                self.add("mcap-unreadable", 0, f"cannot be read: {exc.strerror or exc}")
            except Exception as exc:  # noqa: BLE001 - a damaged file gives a finding, never a traceback
                self.add("mcap-record", 0, f"could not be checked: {type(exc).__name__}: {exc}")
        return self.findings

    def walk(self, data: _Stream) -> tuple[int, Footer] | None:
        """Read the records in file order; return the Footer and its offset when one is reached."""
        size = data.size
        if data.read(8) != MAGIC:
            self.add("mcap-magic", 0, "does not start with the MCAP magic: not an MCAP file")
            return None
        self.tail = data.bytes_at(size - 8, 8) if size >= 16 else b""
        if self.tail != MAGIC:
            self.add("mcap-magic", max(size - 8, 0), "does not end with the MCAP magic (truncated?)")
        last_chunk, end = -1, 8
        for pos, op, end, rec, crc in data.records():
            if isinstance(rec, Exception):
                self.add("mcap-record", pos, f"malformed record (opcode 0x{op:02x}): {rec or type(rec).__name__}")
                continue
            if pos == 8 and not isinstance(rec, Header):
                self.add("mcap-header", 8, "the first record is not a Header")
            if isinstance(rec, Chunk):
                self.chunk(pos, end - pos, rec)
                last_chunk = pos
            elif isinstance(rec, MessageIndex):
                self.message_index(pos, rec, last_chunk)
            elif isinstance(rec, DataEnd):
                if rec.data_section_crc not in (0, crc):
                    self.add("mcap-data-crc", pos, f"DataEnd CRC {rec.data_section_crc:#010x}, computed {crc:#010x}")
                self.data_end = end
            elif isinstance(rec, Statistics):
                self.stats = (pos, rec)
            elif isinstance(rec, ChunkIndex):
                self.chunk_index(pos, rec)
            elif isinstance(rec, Footer):
                return pos, rec
            else:
                self.record(pos, rec)
        self.add("mcap-footer", min(end, size), f"file ends ({size} bytes) without a Footer (truncated)")
        return None

    def record(self, pos: int, rec: Any) -> None:
        """A Schema, Channel or Message record, at top level or inside the chunk at ``pos``."""
        if isinstance(rec, Message):
            self.counts[rec.channel_id] += 1
            if (Channel, rec.channel_id) not in self.defs:
                self.defs[(Channel, rec.channel_id)] = (pos, None)  # reported once
                self.add("mcap-channel", pos, f"message on channel {rec.channel_id}, defined by no Channel before it")
        elif isinstance(rec, (Schema, Channel)):
            first = self.defs.setdefault((type(rec), rec.id), (pos, rec))[1]
            what = "mcap-schema" if isinstance(rec, Schema) else "mcap-channel"
            if first is not None and first != rec:
                self.add(what, pos, f"{type(rec).__name__} {rec.id} differs from its first definition")
            if isinstance(rec, Schema) and not (rec.encoding == "jsonschema" or (
                    rec.encoding == "protobuf" and rec.name.startswith("foxglove."))):
                self.add(what, pos, f"schema {rec.name!r} ({rec.encoding}) is neither foxglove.* protobuf nor jsonschema")

    def chunk(self, pos: int, length: int, chunk: Chunk) -> None:
        inner: dict[int, tuple[int, int]] = {}
        self.chunks.add(pos, (chunk.message_start_time, chunk.message_end_time, length, len(chunk.data)))
        self.inner = (pos, inner)
        if chunk.compression not in ("zstd", ""):
            self.add("mcap-chunk", pos, f"chunk compression {chunk.compression!r} is not zstd")
            return
        try:
            raw = zstandard.decompress(chunk.data, chunk.uncompressed_size) if chunk.compression else chunk.data
        except zstandard.ZstdError as exc:
            self.add("mcap-chunk", pos, f"chunk does not decompress: {exc}")
            return
        crc = zlib.crc32(raw)
        if len(raw) != chunk.uncompressed_size or chunk.uncompressed_crc not in (0, crc):
            self.add("mcap-chunk-crc", pos, f"chunk CRC {chunk.uncompressed_crc:#010x} ({chunk.uncompressed_size} "
                     f"bytes), computed {crc:#010x} ({len(raw)} bytes)")
        for at, op, _end, rec in _records(raw, 0):
            if isinstance(rec, Exception):
                self.add("mcap-chunk", pos, f"malformed record (opcode 0x{op:02x}) at offset {at} inside the chunk")
                return
            self.record(pos, rec)
            if isinstance(rec, Message):
                inner[at] = (rec.channel_id, rec.log_time)
        times = [t for _c, t in inner.values()]
        if times and (min(times), max(times)) != (chunk.message_start_time, chunk.message_end_time):
            self.add("mcap-chunk", pos, f"chunk times {chunk.message_start_time}..{chunk.message_end_time}, "
                     f"its messages span {min(times)}..{max(times)}")

    def message_index(self, pos: int, index: MessageIndex, chunk_at: int) -> None:
        self.message_indexes[0].append(pos)
        self.message_indexes[1].append(index.channel_id)
        inner = self.inner[1] if self.inner[0] == chunk_at else {}
        for log_time, offset in index.records:
            if inner.get(offset) != (index.channel_id, log_time):
                self.add("mcap-message-index", pos, f"entry (time {log_time}, offset {offset}) does not point at a "
                         f"message of channel {index.channel_id} in the chunk at byte {chunk_at}")
                return

    def chunk_index(self, pos: int, ci: ChunkIndex) -> None:
        """One summary ChunkIndex against the chunk and message indexes the data section held."""
        said = (ci.message_start_time, ci.message_end_time, ci.chunk_length, ci.compressed_size)
        chunk = self.chunks.index(ci.chunk_start_offset)
        if chunk is None:
            self.add("mcap-chunk-index", pos, f"points at byte {ci.chunk_start_offset}, not a Chunk record")
            return
        if said != chunk:
            self.add("mcap-chunk-index", pos, f"disagrees with the chunk at byte {ci.chunk_start_offset} "
                     f"(times {ci.message_start_time}..{ci.message_end_time}, length or size)")
        offsets, channels = self.message_indexes
        for channel, offset in ci.message_index_offsets.items():
            k = bisect_left(offsets, offset)
            if k == len(offsets) or offsets[k] != offset or channels[k] != channel:
                self.add("mcap-chunk-index", pos, f"byte {offset} is no MessageIndex of channel {channel}")

    def cross_check(self, data: _Stream, fpos: int, footer: Footer) -> None:
        """Summary against data: summary CRC, chunk indexes, statistics, channels' schemas."""
        if data.bytes_at(fpos + 29, 8) != MAGIC and self.tail == MAGIC:
            self.add("mcap-magic", fpos + 29, "no MCAP magic right after the Footer")
        if self.data_end is None:
            self.add("mcap-record", fpos, "no DataEnd record before the Footer")
        if footer.summary_start == 0:
            self.add("mcap-summary", fpos, "no summary section (the Footer's summary_start is 0)")
            return
        if self.data_end is not None and footer.summary_start != self.data_end:
            self.add("mcap-summary", fpos, f"summary_start {footer.summary_start}, DataEnd ends at {self.data_end}")
        crc = data.crc_of(footer.summary_start, min(fpos + 25, data.size))
        if footer.summary_crc not in (0, crc):
            self.add("mcap-summary-crc", footer.summary_start,
                     f"summary CRC {footer.summary_crc:#010x} in the Footer, computed {crc:#010x}")
        for pos in self.chunks.unindexed():
            self.add("mcap-chunk-index", pos, "chunk missing from the summary's chunk index")
        self.check_statistics(fpos)
        for (kind, _id), (pos, channel) in sorted(self.defs.items(), key=lambda kv: kv[1][0]):
            if kind is Channel and channel is not None and (Schema, channel.schema_id) not in self.defs:
                self.add("mcap-schema", pos, f"channel {channel.topic}: schema {channel.schema_id} does not exist")

    def check_statistics(self, footer_at: int) -> None:
        if self.stats is None:
            self.add("mcap-statistics", footer_at, "the summary has no Statistics record")
            return
        pos, st = self.stats
        total = sum(self.counts.values())
        if st.message_count != total:
            self.add("mcap-statistics", pos, f"message_count {st.message_count}, the file holds {total} messages")
        for cid in sorted(set(st.channel_message_counts) | set(self.counts)):
            said, got = st.channel_message_counts.get(cid, 0), self.counts.get(cid, 0)
            if said != got:
                self.add("mcap-statistics", pos, f"channel {cid}: count {said}, the file holds {got} messages")
        if st.chunk_count != len(self.chunks):
            self.add("mcap-statistics", pos, f"chunk_count {st.chunk_count}, the file holds {len(self.chunks)}")


class _Chunks:
    """The data section's chunks in file order: offset, times, length, size, and whether an index named it."""

    def __init__(self) -> None:
        self.offsets = array("q")
        self._fields = array("q")  # 4 per chunk: start time, end time, record length, compressed size
        self._indexed = bytearray()

    def __len__(self) -> int:
        return len(self.offsets)

    def add(self, pos: int, fields: tuple[int, int, int, int]) -> None:
        self.offsets.append(pos)
        self._fields.extend(fields)
        self._indexed.append(0)

    def index(self, pos: int) -> tuple[int, ...] | None:
        """The chunk at byte ``pos`` (marked as indexed), else ``None``."""
        k = bisect_left(self.offsets, pos)
        if k == len(self.offsets) or self.offsets[k] != pos:
            return None
        self._indexed[k] = 1
        return tuple(self._fields[4 * k : 4 * k + 4])

    def unindexed(self) -> list[int]:
        return [pos for pos, seen in zip(self.offsets, self._indexed, strict=True) if not seen]


def check_mcap(dataset: Dataset) -> list[Finding]:
    """Each episode's ``streams.mcap`` is structurally sound and self-consistent, like ``mcap doctor``."""
    out: list[Finding] = []
    for entry in dataset.manifest.episodes:
        out += _Scan(dataset.path / entry.dir / MCAP, entry.id, _reingest(dataset, entry)).run()
    return out


def _topic_counts(path: Path) -> Counter[str]:
    """Messages per topic, from the MCAP summary statistics."""
    with path.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError("the MCAP has no summary statistics")
    counts: Counter[str] = Counter()
    for cid, n in summary.statistics.channel_message_counts.items():
        counts[summary.channels[cid].topic] += n
    return counts


def check_row_counts(dataset: Dataset) -> list[Finding]:
    """Table rows match the MCAP's message counts and the episode row; frame indexes and times are ordered."""
    return [f for entry in dataset.manifest.episodes for f in _episode_rows(dataset, entry)]


_ROW_COLUMNS: dict[str, list[str] | None] = {  # what the row checks read of each table: columns, not Python rows
    "episode": None, "frames": ["stream", "frame_index", "timestamp_ns"], "joints": ["timestamp_ns"],
}


def _sensor_counts(path: Path) -> Counter[str]:
    """Rows per sensor of an ``imu`` table, counted a batch at a time: an hour of D435i IMU is 2.3 million rows."""
    counts: Counter[str] = Counter()
    with pq.ParquetFile(path) as table:
        if "sensor" not in table.schema_arrow.names:
            raise pa.ArrowInvalid(f"no column 'sensor' in {', '.join(table.schema_arrow.names)}")
        for batch in table.iter_batches(batch_size=1 << 16, columns=["sensor"]):
            for item in pc.value_counts(batch.column(0)).to_pylist():
                counts[item["values"]] += item["counts"]
    return counts


_NO_ROWS = (np.zeros(0, np.float64), np.zeros(0, np.int64), np.zeros(0, bool))


def _per_stream(frames: pa.Table) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per stream, in table order: frame_index (float, NaN where null), timestamp_ns (0 where null), and which are set."""
    if not {"stream", "frame_index", "timestamp_ns"} <= set(frames.column_names) or frames.num_rows == 0:
        return {}
    out = {}
    streams = frames.column("stream")
    for name in pc.unique(streams).to_pylist():
        if name is None:
            continue
        rows = frames.filter(pc.equal(streams, name))
        index = rows.column("frame_index").cast(pa.float64()).to_numpy()
        stamps = rows.column("timestamp_ns")
        valid = pc.is_valid(stamps).to_numpy(zero_copy_only=False)
        out[name] = (index, pc.fill_null(stamps, 0).to_numpy(), valid)
    return out


def _value(x: float) -> object:
    return None if np.isnan(x) else int(x)


def _episode_rows(dataset: Dataset, entry: EpisodeEntry) -> list[Finding]:
    out: list[Finding] = []
    folder, hint = dataset.path / entry.dir, _reingest(dataset, entry)

    def bad(check: str, table: str, message: str, frame: int | None = None) -> None:
        file = folder / TABLE_FILES.get(table, table)
        out.append(Finding(ERROR, check, message, str(file), None, entry.id, frame, hint))

    try:
        topics = _topic_counts(folder / MCAP)
    except (*_DAMAGE, OSError, AttributeError) as exc:
        bad("row-count", MCAP, f"message counts unreadable, rows not compared: {exc or type(exc).__name__}")
        return out
    tables: dict[str, pa.Table] = {}  # the tables that read (an unlisted one reads as empty)
    for name, columns in _ROW_COLUMNS.items():
        try:
            file = TABLE_FILES[name]
            tables[name] = pq.read_table(folder / file, columns=columns) if file in entry.files else pa.table({})
        except (OSError, pa.ArrowException) as exc:
            bad("row-count", name, f"table does not read: {exc}")
    sensors: Counter[str] = Counter()
    imu_read = True
    try:
        if TABLE_FILES["imu"] in entry.files:
            sensors = _sensor_counts(folder / TABLE_FILES["imu"])
    except (OSError, pa.ArrowException) as exc:
        bad("row-count", "imu", f"table does not read: {exc}")
        imu_read = False
    frames, joints = (tables.get(t, pa.table({})) for t in ("frames", "joints"))
    per_stream = _per_stream(frames)
    image_streams = {t.split("/")[1] for t in topics if t.endswith("/image") and t.count("/") == 2}
    for stream in sorted(set(per_stream) | image_streams) if "frames" in tables else ():
        index, stamps, valid = per_stream.get(stream, _NO_ROWS)
        msgs = topics[f"/{stream}/image"]
        if len(index) != msgs:
            bad("row-count", "frames", f"stream {stream}: {len(index)} rows, {msgs} messages on /{stream}/image")
        wrong = np.flatnonzero(index != np.arange(len(index)))
        if len(wrong):
            bad("frame-index", "frames", f"stream {stream}: frame_index {_value(index[wrong[0]])} at position "
                f"{int(wrong[0])} (must be 0..n-1)", int(wrong[0]))
        back = np.flatnonzero(~valid[1:] | ~valid[:-1] | (stamps[1:] < stamps[:-1]))
        if len(back):
            at = int(back[0]) + 1
            bad("timestamp-order", "frames", f"stream {stream}: timestamp_ns decreases or is null at {at}", at)
    n_joints = joints.num_rows
    if "joints" in tables and n_joints != topics["/joints"]:
        bad("row-count", "joints", f"{n_joints} rows, {topics['/joints']} messages on /joints")
    for sensor in sorted(set(sensors) | {t[5:] for t in topics if t.startswith("/imu/")}) if imu_read else ():
        if sensors[sensor] != topics[f"/imu/{sensor}"]:
            bad("row-count", "imu", f"{sensors[sensor]} {sensor} rows, {topics[f'/imu/{sensor}']} messages "
                f"on /imu/{sensor}")
    if len(tables) < len(_ROW_COLUMNS) or not imu_read:  # a table that does not read is reported above
        return out
    row = tables["episode"].to_pydict()
    if len(row.get("episode", [])) != 1:
        bad("episode-row", "episode", f"{len(row.get('episode', []))} rows, expected 1")
        return out
    actual = {"color_frames": len(per_stream.get("color", _NO_ROWS)[0]),
              "depth_frames": len(per_stream.get("depth", _NO_ROWS)[0]),
              "joint_samples": n_joints, "imu_samples": sum(sensors.values())}
    for column, n in actual.items():
        if row.get(column, [n])[0] not in (None, n):
            bad("episode-row", "episode", f"{column} is {row[column][0]}, the tables hold {n}")
    return out
