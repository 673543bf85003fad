"""``mcap.writer.Writer`` with its chunk compression spread over a thread pool.

The mcap writer compresses each chunk (zstd, plus the chunk's CRC32) in the
thread that appends messages. For RGB-D episodes that is most of ingest's work
(depth is ~600 kB a frame and barely compresses 3:1), so one thread set the pace
of every ingest. Here the chunk is handed to a pool when it is closed and written
when its turn comes, in the order chunks were closed, so the file is byte for
byte what ``mcap.writer.Writer`` writes (zstd is deterministic at a given level):
only where the CPU time is spent changes.

The writer's state is mcap's own; this subclass replaces only its private
chunk-finalising step and its list of chunk indexes (name-mangled ``_Writer__*``
attributes of mcap 1.x, pinned in ``pyproject.toml``), and writes anything that
is not a chunk only once the chunks before it are written. The chunk indexes are
kept as their records (:class:`PackedChunkIndexes`), so what the writer holds
until ``finish`` stays small. ``flush()`` closes the chunk in progress, as
mcap's does; closed chunks reach the stream as their compression finishes, and
:meth:`drain` (called by ``finish``, ``add_metadata`` and ``add_attachment``)
waits for all of them.
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

_LOCAL = threading.local()
_RECORD_LENGTH = struct.Struct("<Q")


@dataclass(frozen=True)
class _Closed:
    """A closed chunk waiting for its compressed bytes."""

    size: int
    start: int
    end: int
    indices: dict[int, MessageIndex]
    packed: Future[tuple[str, bytes, int]]


def _pack(compression: CompressionType, data: bytes, crc: bool) -> tuple[str, bytes, int]:
    """Compression name, compressed bytes and CRC32 of one chunk, as ``mcap.writer.Writer`` computes them."""
    if compression == CompressionType.ZSTD:
        cctx = getattr(_LOCAL, "zstd", None)
        if cctx is None:
            cctx = _LOCAL.zstd = zstandard.ZstdCompressor()  # what zstandard.compress uses: level 3
        name, packed = "zstd", cctx.compress(data)
    elif compression == CompressionType.LZ4:
        name, packed = "lz4", lz4.frame.compress(data)
    else:
        name, packed = "", data
    return name, packed, zlib.crc32(data) if crc else 0


class _Record:
    """One serialised record, written as is into mcap's summary."""

    def __init__(self, data: memoryview) -> None:
        self._data = data

    def write(self, stream: RecordBuilder) -> None:
        stream.write(self._data)


class PackedChunkIndexes:
    """The chunk indexes an MCAP writer keeps for its summary, kept as their serialised records.

    mcap's writer holds a ``ChunkIndex`` object for every chunk until ``finish``
    (~530 bytes each, ~13 MB for the ~25,000 chunks of an hour of RGB-D at 1 MiB);
    their records are ~100 bytes, the size they take in the summary anyway. Iterating yields
    objects whose ``write`` copies one record, which is all ``Writer.finish`` asks.
    """

    def __init__(self) -> None:
        self._records = bytearray()
        self._count = 0
        self._builder = RecordBuilder()

    def append(self, index: ChunkIndex) -> None:
        index.write(self._builder)
        self._records += self._builder.end()
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[_Record]:
        data, off = memoryview(self._records), 0
        while off < len(data):
            end = off + 9 + _RECORD_LENGTH.unpack_from(data, off + 1)[0]  # opcode, uint64 length, body
            yield _Record(data[off:end])
            off = end


class ParallelChunkWriter(McapWriter):
    """An MCAP writer whose closed chunks are compressed on ``pool``; at most ``depth`` wait at once."""

    def __init__(self, output: Any, *, pool: ThreadPoolExecutor, depth: int = 4, **kwargs: Any) -> None:
        super().__init__(output, **kwargs)
        self._Writer__chunk_indices = PackedChunkIndexes()
        self._pool = pool
        self._depth = max(1, depth)
        self._closed: deque[_Closed] = deque()

    def _Writer__finalize_chunk(self) -> None:  # noqa: N802 - replaces mcap's private step
        builder = self._Writer__chunk_builder  # type: ignore[attr-defined]
        if not builder or builder.num_messages == 0:
            return
        self._Writer__statistics.chunk_count += 1  # type: ignore[attr-defined]
        data = builder.end()
        packed = self._pool.submit(_pack, self._Writer__compression, data, self._Writer__enable_crcs)  # type: ignore[attr-defined]
        self._closed.append(_Closed(len(data), builder.message_start_time, builder.message_end_time,
                                    dict(builder.message_indices), packed))
        builder.reset()  # clears the index dict, not the MessageIndex objects kept above
        while self._closed and (len(self._closed) > self._depth or self._closed[0].packed.done()):
            self._write_oldest()

    def drain(self) -> None:
        """Write every closed chunk (in order)."""
        while self._closed:
            self._write_oldest()

    def _write_oldest(self) -> None:
        """Write the oldest closed chunk, its message indexes and its chunk index, as mcap's writer does."""
        closed = self._closed.popleft()
        compression, packed, crc = closed.packed.result()
        records = self._Writer__record_builder  # type: ignore[attr-defined]
        stream = self._Writer__stream  # type: ignore[attr-defined]
        chunk = Chunk(compression=compression, data=packed, message_start_time=closed.start,
                      message_end_time=closed.end, uncompressed_crc=crc, uncompressed_size=closed.size)
        self._Writer__flush()  # type: ignore[attr-defined]
        chunk_start_offset = stream.tell()
        chunk.write(records)
        chunk_size = records.count
        index = ChunkIndex(message_start_time=closed.start, message_end_time=closed.end,
                           chunk_start_offset=chunk_start_offset, chunk_length=chunk_size, message_index_offsets={},
                           message_index_length=0, compression=compression, compressed_size=len(packed),
                           uncompressed_size=closed.size)
        self._Writer__flush()  # type: ignore[attr-defined]
        message_index_start = stream.tell()
        if self._Writer__index_types & IndexType.MESSAGE:  # type: ignore[attr-defined]
            for channel, message_index in closed.indices.items():
                index.message_index_offsets[channel] = message_index_start + records.count
                message_index.write(records)
        index.message_index_length = records.count
        self._Writer__flush()  # type: ignore[attr-defined]
        self._Writer__chunk_indices.append(index)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.drain()
        super().add_metadata(name, data)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        self.drain()
        super().add_attachment(create_time, log_time, name, media_type, data)

    def finish(self) -> None:
        self._Writer__finalize_chunk()
        self.drain()
        super().finish()
