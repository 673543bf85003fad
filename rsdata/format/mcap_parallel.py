"""``mcap.writer.Writer`` with its chunk compression spread over a thread pool.

The mcap writer compresses each chunk (zstd, plus the chunk's CRC32) in the
thread that appends messages. For RGB-D episodes that is most of ingest's work
(depth is ~600 kB a frame and barely compresses 3:1), so one thread set the pace
of every ingest. Here the chunk is handed to a pool when it is closed and written
when its turn comes, in the order chunks were closed, so the file is byte for
byte what ``mcap.writer.Writer`` writes (zstd is deterministic at a given level):
only where the CPU time is spent changes.

The writer's state is mcap's own; this subclass replaces only its private
chunk-finalising step (name-mangled ``_Writer__*`` attributes of mcap 1.x,
pinned in ``pyproject.toml``) and writes anything that is not a chunk only once
the chunks before it are written. ``flush()`` closes the chunk in progress, as
mcap's does; closed chunks reach the stream as their compression finishes, and
:meth:`drain` (called by ``finish``, ``add_metadata`` and ``add_attachment``)
waits for all of them.
"""

from __future__ import annotations

import threading
import zlib
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import lz4.frame
import zstandard
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

_LOCAL = threading.local()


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


class ParallelChunkWriter(McapWriter):
    """An MCAP writer whose closed chunks are compressed on ``pool``; at most ``depth`` wait at once."""

    def __init__(self, output: Any, *, pool: ThreadPoolExecutor, depth: int = 4, **kwargs: Any) -> None:
        super().__init__(output, **kwargs)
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
        self._Writer__chunk_indices.append(index)  # type: ignore[attr-defined]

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
