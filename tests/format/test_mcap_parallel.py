"""The parallel-compression MCAP writer writes exactly the bytes mcap's own Writer writes.

Oracle: ``mcap.writer.Writer`` on the same calls; the files are also read back with mcap's reader.
"""

from __future__ import annotations

import io
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from rsdata.format.mcap_parallel import ParallelChunkWriter


def script(writer: McapWriter, flush_every: int) -> None:
    """The kind of calls an episode makes: chunks closed by size and by flush, metadata, channels added late."""
    rng = np.random.default_rng(0)
    writer.start(profile="test", library="test")
    schema = writer.register_schema(name="raw", encoding="", data=b"")
    depth = writer.register_channel(topic="/depth", message_encoding="raw", schema_id=schema)
    for i in range(60):
        if i == 30:
            late = writer.register_channel(topic="/late", message_encoding="raw", schema_id=schema)
        noise = rng.integers(0, 4000, 40_000, dtype=np.uint16).tobytes()
        writer.add_message(depth, log_time=i * 1000, data=noise, publish_time=i * 1000, sequence=i)
        if i >= 30:
            writer.add_message(late, log_time=i * 1000 + 1, data=b"x" * 300, publish_time=i * 1000 + 1)
        if flush_every and i % flush_every == flush_every - 1:
            writer.flush()
        if i == 45:
            writer.add_metadata("mid", {"i": str(i)})
    writer.add_metadata("end", {"n": "60"})
    writer.finish()


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
@pytest.mark.parametrize("flush_every", [0, 7])
@pytest.mark.parametrize("depth", [1, 4])
def test_the_bytes_are_mcaps_own(compression: CompressionType, flush_every: int, depth: int) -> None:
    want, got = io.BytesIO(), io.BytesIO()
    script(McapWriter(want, chunk_size=200_000, compression=compression), flush_every)
    with ThreadPoolExecutor(2) as pool:
        script(ParallelChunkWriter(got, pool=pool, depth=depth, chunk_size=200_000, compression=compression), flush_every)
    assert got.getvalue() == want.getvalue()
    reader = make_reader(io.BytesIO(got.getvalue()))
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 90 and len(summary.chunk_indexes) > 3
    assert [m.log_time for _s, _c, m in reader.iter_messages(topics=["/depth"])] == [i * 1000 for i in range(60)]


def test_a_compression_error_reaches_the_caller() -> None:
    class Broken(ThreadPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def, override]
            return super().submit(lambda: (_ for _ in ()).throw(MemoryError("no room")))

    with Broken(1) as pool, pytest.raises(MemoryError, match="no room"):
        script(ParallelChunkWriter(io.BytesIO(), pool=pool, chunk_size=200_000), 0)


class _Sink(io.RawIOBase):
    """A stream that keeps nothing: what the writer holds in memory is all that tracemalloc sees grow."""

    def __init__(self) -> None:
        self.size = 0

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:  # type: ignore[no-untyped-def, override]
        self.size += len(data)
        return len(data)

    def tell(self) -> int:
        return self.size


def held_per_chunk(make: object, chunks: int) -> float:
    """Bytes the writer holds per chunk once ``chunks`` one-message chunks are written (before ``finish``)."""
    import tracemalloc

    writer = make(_Sink())  # type: ignore[operator]
    writer.start(profile="test", library="test")
    schema = writer.register_schema(name="raw", encoding="", data=b"")
    channels = [writer.register_channel(topic=f"/{k}", message_encoding="raw", schema_id=schema) for k in range(2)]
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for i in range(chunks):
            writer.add_message(channels[i % 2], log_time=i, data=b"x" * 100, publish_time=i)
            writer.add_message(channels[1 - i % 2], log_time=i, data=b"y" * 100, publish_time=i)
            writer.flush()
        if hasattr(writer, "drain"):
            writer.drain()
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    writer.finish()
    return held / chunks


def test_the_chunk_indexes_kept_until_finish_are_their_records_not_objects() -> None:
    mcap_own = held_per_chunk(lambda out: McapWriter(out, chunk_size=1 << 20), 2000)
    with ThreadPoolExecutor(2) as pool:
        ours = held_per_chunk(lambda out: ParallelChunkWriter(out, pool=pool, chunk_size=1 << 20), 2000)
    # a chunk index record with two channels is 97 bytes (MCAP spec: a 9-byte head, then 8+8+8+8+4+2*10+8+4+"zstd"+8+8);
    # measured: ~107 a chunk against mcap's own ~530
    assert ours < 150 < 400 < mcap_own
