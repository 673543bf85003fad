"""Read an rsdata dataset: episodes, tables, and decoded frames by index.

Only episodes the manifest lists exist; temporary or superseded folders are
invisible. Frame *i* of a stream is located through the ``frames`` table (its
timestamp is the MCAP log time and its index the message sequence), so random
access reads one MCAP chunk (JPEG/PNG/depth) or the chunks from the preceding
keyframe (H.264), never the whole file.

Reading checks integrity: every table is checked against the manifest (size and
sha256) before it is parsed, and every MCAP chunk decoded is checked against its
CRC (once per open reader), so a damaged file is a located ``DatasetError``
(episode, file, frame, byte offset), never silently changed rows or pixels.
"""

from __future__ import annotations

import heapq
import json
import struct
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Chunk, ChunkIndex, Message
from mcap.stream_reader import CRCValidationError, breakup_chunk

from rsdata.errors import DatasetError
from rsdata.format import align, codecs, mcap_streams, tables
from rsdata.format.layout import MCAP, TABLE_FILES
from rsdata.format.manifest import EpisodeEntry, Manifest, read_manifest, sha256_file
from rsdata.format.records import COLOR, DEPTH, JointTrajectory


class Dataset:
    """A dataset folder opened for reading."""

    def __init__(self, path: str | Path, manifest: Manifest | None = None) -> None:
        """Open ``path``; ``manifest``: its manifest already read and checked (ingest, holding the lock)."""
        self.path = Path(path)
        self.manifest: Manifest = manifest if manifest is not None else read_manifest(self.path)

    def __repr__(self) -> str:
        return f"Dataset({str(self.path)!r}, episodes={len(self)})"

    def __len__(self) -> int:
        return len(self.manifest.episodes)

    @property
    def episode_ids(self) -> list[str]:
        """Episode ids in manifest order."""
        return [e.id for e in self.manifest.episodes]

    def episode(self, episode: str | int) -> Episode:
        """One episode by id or position."""
        entries = self.manifest.episodes
        if isinstance(episode, int):
            if not -len(entries) <= episode < len(entries):
                raise DatasetError(f"no episode at position {episode} (the dataset has {len(entries)})", self.path)
            return Episode(self, entries[episode])
        entry = self.manifest.get(episode)
        if entry is None:
            raise DatasetError(f"no episode {episode!r} (episodes: {', '.join(self.episode_ids) or 'none'})", self.path)
        return Episode(self, entry)

    def __iter__(self) -> Iterator[Episode]:
        return (Episode(self, e) for e in self.manifest.episodes)

    def table(self, name: str) -> pa.Table:
        """One logical table (``episode``, ``frames``, ``joints``, ``imu``) over all episodes.

        Each episode's file is checked against the manifest first (see :meth:`Episode.check_table`).
        """
        schema = tables.TABLES[name]
        parts = [Episode(self, entry).read_table(name) for entry in self.manifest.episodes
                 if TABLE_FILES[name] in entry.files]
        return pa.concat_tables(parts) if parts else schema.empty_table()

    @property
    def episodes(self) -> pd.DataFrame:
        """The ``episodes`` table: one row per episode."""
        return to_pandas(self.table("episode"))

    @property
    def frames(self) -> pd.DataFrame:
        """The ``frames`` table: one row per camera frame of every stream."""
        return to_pandas(self.table("frames"))

    @property
    def joints(self) -> pd.DataFrame:
        """The ``joints`` table: arm joint samples at their own rate."""
        return to_pandas(self.table("joints"))

    def verify(self) -> list[str]:
        """Check every listed file's size and sha256; return one line per problem."""
        problems = []
        for entry in self.manifest.episodes:
            for name, meta in entry.files.items():
                f = self.path / entry.dir / name
                if not f.exists():
                    problems.append(f"{f}: missing")
                elif f.stat().st_size != meta.bytes or sha256_file(f) != meta.sha256:
                    problems.append(f"{f}: content does not match the manifest's sha256")
        return problems


class DamagedEpisodeWarning(UserWarning):
    """An episode left out because a file of it is damaged (``skip_damaged=True``); the message names both."""

    def __init__(self, episode: str, error: DatasetError) -> None:
        self.episode = episode
        self.error = error
        super().__init__(f"skipped damaged episode {episode}: {error}")


def checked_episodes(dataset: Dataset, episodes: Iterable[str | Episode], skip_damaged: bool = False) -> list[Episode]:
    """``episodes`` (ids or episodes) with their tables checked against the manifest (:meth:`Episode.check_tables`).

    A damaged or missing table raises its ``DatasetError``; with ``skip_damaged`` that
    episode is left out instead, with a :class:`DamagedEpisodeWarning` naming it and the file.
    """
    out = []
    for item in episodes:
        ep = item if isinstance(item, Episode) else dataset.episode(item)
        try:
            ep.check_tables()
        except DatasetError as exc:
            if not skip_damaged:
                raise
            warnings.warn(DamagedEpisodeWarning(ep.id, exc), stacklevel=2)
            continue
        out.append(ep)
    return out


DEFAULT_MAX_OPEN = 16  # episodes a reader process keeps open at once (each holds its MCAP file open)


class OpenEpisodes:
    """Episodes of one dataset by id, at most ``max_open`` at a time; the least recently used is closed first.

    An open :class:`Episode` holds its MCAP file (and its tables once read), so a
    process serving clips from thousands of episodes keeps at most ``max_open``
    files open and that many episodes' frame tables in memory, whatever the
    dataset's size; an episode used again after it was closed is opened again.
    """

    def __init__(self, root: str | Path, max_open: int = DEFAULT_MAX_OPEN) -> None:
        if max_open < 1:
            raise ValueError(f"max_open must be at least 1, not {max_open}")
        self.root, self.max_open = Path(root), max_open
        self._dataset: Dataset | None = None
        self._open: OrderedDict[str, Episode] = OrderedDict()

    def __len__(self) -> int:
        return len(self._open)

    def __contains__(self, episode: object) -> bool:
        return episode in self._open

    def get(self, episode: str) -> Episode:
        """The episode, opened if it is not (closing the least recently used beyond ``max_open``)."""
        ep = self._open.pop(episode, None)
        if ep is None:
            if self._dataset is None:
                self._dataset = Dataset(self.root)
            ep = self._dataset.episode(episode)
        self._open[episode] = ep
        while len(self._open) > self.max_open:
            self._open.popitem(last=False)[1].close()
        return ep

    def close(self) -> None:
        """Close every open episode."""
        while self._open:
            self._open.popitem()[1].close()


@contextmanager
def on_damaged(callback: Callable[[DamagedEpisodeWarning], None]) -> Iterator[None]:
    """Inside, each :class:`DamagedEpisodeWarning` goes to ``callback`` (a CLI prints one line); other warnings as usual."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", DamagedEpisodeWarning)
        shown = warnings.showwarning

        def show(message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any) -> None:
            if isinstance(message, DamagedEpisodeWarning):
                callback(message)
            else:
                shown(message, category, *args, **kwargs)

        warnings.showwarning = show
        yield


_NULLABLE_INTS = {pa.int64(): pd.Int64Dtype(), pa.int32(): pd.Int32Dtype()}


def to_pandas(table: pa.Table) -> pd.DataFrame:
    """A table as pandas with nullable integers, so nanosecond times never pass through float64."""
    return table.to_pandas(types_mapper=_NULLABLE_INTS.get)


def _read_parquet(path: Path, schema: pa.Schema, episode: str | None = None) -> pa.Table:
    try:
        return pq.read_table(path, schema=schema)
    except (OSError, pa.ArrowException, ValueError) as exc:
        who = f"episode {episode}: " if episode else ""
        raise DatasetError(f"{who}table {path.name} does not read: {exc}", path) from exc


# Errors a damaged chunk can raise while it is read or decompressed (CRC mismatches are reported apart).
_CHUNK_ERRORS = (McapError, zstandard.ZstdError, struct.error, ValueError, RuntimeError, UnicodeDecodeError)


CHUNK_CACHE = 4  # decoded MCAP chunks (~1 MiB each) an open episode keeps for the next read


class Episode:
    """One episode: its metadata, frame index, and decoded streams."""

    def __init__(self, dataset: Dataset, entry: EpisodeEntry) -> None:
        self.dataset = dataset
        self.entry = entry
        self.id = entry.id
        self.dir = dataset.path / entry.dir
        self._reader: SeekingReader | None = None
        self._handle: Any = None
        self._streams: dict[str, pd.DataFrame] = {}
        self._crc_checked: set[int] = set()  # offsets of the chunks whose CRC this reader has checked
        # the last chunks decoded (offset -> records): overlapping clips read the same chunks again
        self._chunks: OrderedDict[int, list[Any]] = OrderedDict()
        self._tables_checked: set[str] = set()

    def __repr__(self) -> str:
        return f"Episode({self.id!r})"

    @cached_property
    def info(self) -> dict[str, Any]:
        """The episode's row of the ``episodes`` table, as a dict."""
        row = self.read_table("episode").to_pylist()[0]
        row["streams"] = json.loads(row.pop("streams_json"))
        row["device"] = json.loads(row.pop("device_json"))
        return row

    @cached_property
    def frames(self) -> pd.DataFrame:
        """This episode's rows of the ``frames`` table."""
        return to_pandas(self.read_table("frames"))

    def check_table(self, name: str) -> Path:
        """The path of table ``name`` (``episode``, ``frames``, ``joints``, …) after checking it against the manifest.

        A table the manifest does not list, a missing file, or one whose size or sha256
        differs from the manifest's (truncated, overwritten, a flipped bit) is a
        ``DatasetError`` naming the episode and the file. Checked once per ``Episode``.
        """
        file = TABLE_FILES[name]
        path = self.dir / file
        if file in self._tables_checked:
            return path
        meta = self.entry.files.get(file)
        if meta is None:
            raise DatasetError(f"episode {self.id}: the manifest lists no {file}", path)
        if not path.is_file():
            raise DatasetError(f"episode {self.id}: {file} is missing", path)
        size = path.stat().st_size
        if size != meta.bytes:
            raise DatasetError(f"episode {self.id}: {file} is damaged: {size} bytes, the manifest lists {meta.bytes} "
                               "(truncated or overwritten)", path)
        if sha256_file(path) != meta.sha256:
            raise DatasetError(f"episode {self.id}: {file} is damaged: its sha256 differs from the manifest's", path)
        self._tables_checked.add(file)
        return path

    def check_tables(self) -> None:
        """Check every table the manifest lists for this episode (see :meth:`check_table`)."""
        for name, file in TABLE_FILES.items():
            if file in self.entry.files:
                self.check_table(name)

    def read_table(self, name: str) -> pa.Table:
        """Table ``name`` of this episode, checked against the manifest first (see :meth:`check_table`)."""
        return _read_parquet(self.check_table(name), tables.TABLES[name], self.id)

    def stream_frames(self, stream: str) -> pd.DataFrame:
        """Frame rows of one stream, indexed by ``frame_index``."""
        if stream not in self._streams:
            rows = self.frames[self.frames["stream"] == stream]
            self._streams[stream] = rows.set_index("frame_index", drop=False)
        return self._streams[stream]

    @property
    def mcap_path(self) -> Path:
        """The episode's MCAP file (opens in Foxglove Studio)."""
        return self.dir / MCAP

    def _mcap(self) -> SeekingReader:
        if self._reader is None:
            try:
                self._handle = self.mcap_path.open("rb")
                self._reader = SeekingReader(self._handle)
            except (OSError, McapError) as exc:
                self.close()
                raise DatasetError(f"episode {self.id}: MCAP does not open: {exc}", self.mcap_path) from exc
        return self._reader

    def close(self) -> None:
        """Close the MCAP file if it is open."""
        if self._handle is not None:
            self._handle.close()
        self._handle, self._reader = None, None
        self._crc_checked.clear()
        self._chunks.clear()

    def __enter__(self) -> Episode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _messages(self, stream: str, first: int, last: int) -> Iterator[tuple[int, bytes]]:
        """(frame index, payload) of frames ``first..last`` of ``stream``, in order."""
        rows = self.stream_frames(stream)
        if first < 0 or last >= len(rows) or first > last:
            raise DatasetError(f"{stream} frames {first}..{last} out of range (0..{len(rows) - 1})", self.dir)
        start = int(rows.at[first, "timestamp_ns"])
        end = int(rows.at[last, "timestamp_ns"])
        try:
            for message in self._topic_messages(stream, first, last, start, end):
                if first <= message.sequence <= last:
                    yield message.sequence, message.data
        except McapError as exc:
            raise DatasetError(f"episode {self.id}: MCAP does not read ({stream} frames {first}..{last}): {exc}",
                               self.mcap_path) from exc

    def _topic_messages(self, stream: str, first: int, last: int, start: int, end: int) -> Iterator[Message]:
        """The messages of ``stream`` logged in ``start..end`` (ns), in log-time order, chunk by chunk.

        As the mcap library's ``SeekingReader.iter_messages`` (chunks merged by log time,
        a chunk decompressed only when its turn comes), but each chunk's CRC is checked
        the first time this reader decodes it, and a damaged chunk names its offset.
        """
        reader = self._mcap()
        topic = mcap_streams.image_topic(stream)
        try:
            summary = reader.get_summary()
        except _CHUNK_ERRORS as exc:
            raise DatasetError(f"episode {self.id}, {stream} frames {first}..{last}: the MCAP summary does not read "
                               f"({type(exc).__name__}: {exc}): the file is damaged", self.mcap_path) from exc
        if summary is None or not summary.chunk_indexes:  # no index: a linear read, CRCs checked by the library
            self._handle.seek(0)
            try:
                for _s, _c, message in NonSeekingReader(self._handle, validate_crcs=True).iter_messages(
                        topics=[topic], starting_at=start, ending_at=end):
                    yield message
            except _CHUNK_ERRORS as exc:  # CRCValidationError is a ValueError
                raise DatasetError(f"episode {self.id}, {stream} frames {first}..{last}: the MCAP (no chunk index) "
                                   f"does not read ({type(exc).__name__}: {exc}): the file is damaged",
                                   self.mcap_path) from exc
            return
        channels = {cid for cid, channel in summary.channels.items() if channel.topic == topic}
        chunks = sorted((c for c in summary.chunk_indexes
                         if c.message_start_time <= end and c.message_end_time >= start
                         and (not c.message_index_offsets or channels & c.message_index_offsets.keys())),
                        key=lambda c: (c.message_start_time, c.chunk_start_offset))
        queue: list[tuple[int, int, int, Message]] = []
        for chunk_index in chunks:
            while queue and queue[0][0] < chunk_index.message_start_time:
                yield heapq.heappop(queue)[3]
            for n, record in enumerate(self._chunk_records(chunk_index, stream, first, last)):
                if isinstance(record, Message) and record.channel_id in channels and start <= record.log_time <= end:
                    heapq.heappush(queue, (record.log_time, chunk_index.chunk_start_offset, n, record))
        while queue:
            yield heapq.heappop(queue)[3]

    def _chunk_records(self, index: ChunkIndex, stream: str, first: int, last: int) -> list[Any]:
        """The records of one chunk; its CRC is checked unless this reader checked it before."""
        offset = index.chunk_start_offset
        cached = self._chunks.get(offset)
        if cached is not None:
            self._chunks.move_to_end(offset)
            return cached
        check = offset not in self._crc_checked
        try:
            self._handle.seek(offset + 1 + 8)  # opcode, record length
            chunk = Chunk.read(ReadDataStream(self._handle))
            records = breakup_chunk(chunk, validate_crc=check)
        except CRCValidationError as exc:
            raise self._chunk_error(index, stream, first, last,
                                    f"MCAP chunk CRC mismatch (stored {exc.expected:#010x}, computed "
                                    f"{exc.actual:#010x}): the file is damaged (see `rsdata validate`)") from exc
        except _CHUNK_ERRORS as exc:
            raise self._chunk_error(index, stream, first, last,
                                    f"MCAP chunk does not decode ({type(exc).__name__}: {exc}): the file is damaged "
                                    "(see `rsdata validate`)") from exc
        if check:
            self._crc_checked.add(offset)
        self._chunks[offset] = records
        while len(self._chunks) > CHUNK_CACHE:
            self._chunks.popitem(last=False)
        return records

    def _chunk_error(self, index: ChunkIndex, stream: str, first: int, last: int, problem: str) -> DatasetError:
        """A damaged chunk, located: the episode, the asked-for frames it holds, the file and byte offset."""
        rows = self.stream_frames(stream)
        times = rows["timestamp_ns"].to_numpy(np.int64)
        inside = rows["frame_index"].to_numpy(np.int64)[(times >= index.message_start_time)
                                                        & (times <= index.message_end_time)]
        asked = inside[(inside >= first) & (inside <= last)]
        frame = int(asked[0]) if len(asked) else first
        held = f"; the chunk holds {stream} frames {inside[0]}..{inside[-1]}" if len(inside) else ""
        return DatasetError(f"episode {self.id}, {stream} frame {frame}: {problem}{held}", self.mcap_path,
                            f"chunk at byte {index.chunk_start_offset}")

    def _check_range(self, stream: str, kind: str, start: int, stop: int) -> None:
        spec = next((s for s in self.info["streams"] if s["name"] == stream), None)
        if spec is None or spec["kind"] != kind:
            have = ", ".join(f"{s['name']} ({s['kind']})" for s in self.info["streams"]) or "none"
            raise DatasetError(f"episode {self.id} has no {kind} stream {stream!r} (streams: {have})", self.dir)
        n = len(self.stream_frames(stream))
        if not 0 <= start < stop <= n:
            raise DatasetError(f"{stream} frames {start}..{stop - 1} out of range (0..{n - 1})", self.dir)

    def color(self, start: int, stop: int | None = None, stream: str = COLOR) -> np.ndarray:
        """Colour frames ``start..stop-1`` (one frame if ``stop`` is None) as ``(n, H, W, 3)`` RGB."""
        stop = start + 1 if stop is None else stop
        self._check_range(stream, "color", start, stop)
        return self.color_at(range(start, stop), stream)

    def color_at(self, indices: Sequence[int], stream: str = COLOR, reduce: int = 1) -> np.ndarray:
        """Colour frames at ``indices`` (any order, repeats allowed) as ``(n, H, W, 3)`` RGB.

        The MCAP range spanning them is read once; JPEG/PNG frames not asked for are
        not decoded. ``reduce`` (1, 2, 4, 8) decodes JPEG at 1/reduce size, much
        faster when the caller shrinks the frames anyway.
        """
        decoded = dict(self.iter_color(indices, stream, reduce))
        return np.stack([decoded[int(i)] for i in indices])

    def iter_color(self, indices: Sequence[int], stream: str = COLOR, reduce: int = 1) -> Iterator[tuple[int, np.ndarray]]:
        """``(index, RGB frame)`` for each distinct index of ``indices``, in frame order (see :meth:`color_at`)."""
        wanted = sorted(set(int(i) for i in indices))
        if not wanted:
            raise DatasetError("no frame indices given", self.dir)
        self._check_range(stream, "color", wanted[0], wanted[-1] + 1)
        codec = self.info["color_codec"]
        want = set(wanted)
        if codec == "h264":
            key = int(self.stream_frames(stream).at[wanted[0], "keyframe_index"])
            payloads = [mcap_streams.decode_color_payload(p, codec) for _i, p in self._messages(stream, key, wanted[-1])]
            for i, image in enumerate(codecs.decode_h264(payloads, where=f"{stream} frame {key}"), start=key):
                if i > wanted[-1]:
                    return
                if i in want:
                    yield i, (image if reduce == 1 else codecs.shrink(image, reduce))
            return
        for i, data in self._messages(stream, wanted[0], wanted[-1]):
            if i in want:
                payload = mcap_streams.decode_color_payload(data, codec)
                yield i, codecs.decode_still(payload, where=f"{stream} frame {i}", reduce=reduce)

    def depth(self, start: int, stop: int | None = None, stream: str = DEPTH) -> np.ndarray:
        """Depth frames ``start..stop-1`` as ``(n, H, W)`` uint16 device units (× depth_scale = metres)."""
        stop = start + 1 if stop is None else stop
        return self.depth_at(range(start, stop), stream)

    def depth_at(self, indices: Sequence[int], stream: str = DEPTH) -> np.ndarray:
        """Depth frames at ``indices`` as ``(n, H, W)`` uint16 device units, reading their MCAP range once."""
        wanted = sorted(set(int(i) for i in indices))
        if not wanted:
            raise DatasetError("no frame indices given", self.dir)
        self._check_range(stream, "depth", wanted[0], wanted[-1] + 1)
        want = set(wanted)
        decoded = {i: mcap_streams.decode_raw_image(d) for i, d in self._messages(stream, wanted[0], wanted[-1]) if i in want}
        return np.stack([decoded[int(i)] for i in indices])

    def joints(self) -> JointTrajectory | None:
        """The arm trajectory attached to this episode, if any."""
        if TABLE_FILES["joints"] not in self.entry.files:
            return None
        table = self.read_table("joints")
        return JointTrajectory(
            names=tuple(self.info["joint_names"]),
            timestamp_ns=table.column("timestamp_ns").to_numpy(),
            position=np.array(table.column("position").to_pylist(), dtype=np.float64),
            velocity=np.array(table.column("velocity").to_pylist(), dtype=np.float64),
            effort=np.array(table.column("effort").to_pylist(), dtype=np.float64),
            source=self.info["source"],
        )

    def joints_at(self, stream: str = COLOR) -> np.ndarray:
        """Joint positions interpolated at each frame time of ``stream`` (NaN outside the log)."""
        joints = self.joints()
        times = self.stream_frames(stream)["timestamp_ns"].to_numpy()
        if joints is None:
            return np.full((len(times), 0), np.nan)
        return align.interpolate_at(joints.timestamp_ns, joints.position, times)
