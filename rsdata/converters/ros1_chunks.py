"""The messages of a ROS1 bag in bag-time order, each chunk read and decompressed once.

rosbags' ``Reader.messages`` merges the per-connection indexes by time and keeps
one decompressed chunk: wherever messages of equal or overlapping times sit in
different chunks (every librealsense frame splits its image and metadata across
a chunk boundary), it decompresses the same chunk again. On a 640x480 RGB-D bag
that is five decompressions a chunk. This reader walks the chunks that hold a
wanted connection in file order, decompresses each once and merges their
messages by time with a buffer bounded by how far chunks overlap in time (read
from the chunk infos). rosbags still parses the index; the records inside a
chunk are walked here (``op=2`` message data; ``op=7`` connection copies skipped).

Order is rosbags' own: by time, ties in the order the connections were given,
then file order.
"""

from __future__ import annotations

import bisect
import heapq
import struct
from array import array
from collections import defaultdict
from collections.abc import Callable, Collection, Iterator, MutableMapping, Sequence
from typing import Any, overload

from rosbags.interfaces import Connection
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import ReaderError
from rosbags.rosbag1.reader import Chunk, ChunkInfo

_U32 = struct.Struct("<I")
_MSGDATA, _CONNECTION = 2, 7


class ChunkInfos(Sequence[ChunkInfo]):
    """A bag's chunk infos as flat arrays: ~56 bytes a chunk where rosbags' ``ChunkInfo`` tuples take ~450.

    Items are rosbags' own ``ChunkInfo``, made when asked for.
    """

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self._pos, self._start, self._end = array("q"), array("q"), array("q")
        self._first = array("q", [0])  # chunk k's connection counts are _cids/_counts[_first[k]:_first[k + 1]]
        self._cids, self._counts = array("I"), array("I")

    def append(self, info: ChunkInfo) -> None:
        if not 0 <= info.pos < 2**63:
            raise ReaderError(f"chunk info names chunk position {info.pos}, past any file")
        self._pos.append(info.pos)
        self._start.append(info.start_time)
        self._end.append(info.end_time)
        for cid, count in info.connection_counts.items():
            self._cids.append(cid)
            self._counts.append(count)
        self._first.append(len(self._cids))

    def __len__(self) -> int:
        return len(self._pos)

    @overload
    def __getitem__(self, k: int) -> ChunkInfo: ...
    @overload
    def __getitem__(self, k: slice) -> list[ChunkInfo]: ...
    def __getitem__(self, k: int | slice) -> ChunkInfo | list[ChunkInfo]:
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        if k < 0:
            k += len(self)
        if not 0 <= k < len(self):
            raise IndexError("chunk info index out of range")
        a, b = self._first[k], self._first[k + 1]
        return ChunkInfo(self._pos[k], self._start[k], self._end[k], dict(zip(self._cids[a:b], self._counts[a:b], strict=True)))


class Chunks(MutableMapping[int, Chunk]):
    """A bag's chunk headers (data position, size, decompressor) by chunk position, as flat arrays.

    ~25 bytes a chunk where rosbags' ``Chunk`` tuples in a dict take ~250. A chunk
    set again (tests wrap a decompressor to count its calls) is kept as given.
    """

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self._pos, self._datapos, self._datasize = array("q"), array("q"), array("q")
        self._codec, self._decompressors = array("B"), list[Callable[[bytes], bytes]]()
        self._replaced: dict[int, Chunk] = {}

    def __setitem__(self, pos: int, chunk: Chunk) -> None:
        if pos in self._replaced or (self._pos and pos <= self._pos[-1]):
            self._replaced[pos] = chunk  # not appended in file order: rosbags' open appends, tests replace
            return
        if chunk.decompressor not in self._decompressors:
            self._decompressors.append(chunk.decompressor)
        self._pos.append(pos)
        self._datapos.append(chunk.datapos)
        self._datasize.append(chunk.datasize)
        self._codec.append(self._decompressors.index(chunk.decompressor))

    def __getitem__(self, pos: int) -> Chunk:
        if pos in self._replaced:
            return self._replaced[pos]
        k = bisect.bisect_left(self._pos, pos)
        if k == len(self._pos) or self._pos[k] != pos:
            raise KeyError(pos)
        return Chunk(self._datasize[k], self._datapos[k], self._decompressors[self._codec[k]])

    def __delitem__(self, pos: int) -> None:
        raise TypeError("a bag's chunk table is read-only")

    def __iter__(self) -> Iterator[int]:
        yield from self._pos
        yield from (p for p in self._replaced if not self._known(p))

    def __len__(self) -> int:
        return len(self._pos) + sum(1 for p in self._replaced if not self._known(p))

    def _known(self, pos: int) -> bool:
        k = bisect.bisect_left(self._pos, pos)
        return k < len(self._pos) and self._pos[k] == pos


class _Stored:
    """What :meth:`LeanIndexReader.read_chunk_info` returns: the info itself went into :class:`ChunkInfos`."""


_STORED = _Stored()


class LeanIndexReader(Ros1Reader):
    """rosbags' ROS1 reader with a bag's index kept small: no per-message index, flat chunk tables.

    ``Reader.open`` keeps an ``IndexData`` for every message (~140 bytes each,
    ~4 kB a librealsense frame with its metadata and IMU) and a ``ChunkInfo`` and
    ``Chunk`` for every chunk (~700 bytes): memory that grows with the recording,
    ~90 MB for an hour of 640x480 RGB-D. Reading chunk by chunk needs only the
    chunk infos, so the index records are still read and checked by rosbags but
    only counted, and chunk infos and headers go to flat arrays as rosbags reads
    them (:class:`ChunkInfos`, :class:`Chunks`: ~80 bytes a chunk), so no list of
    tuples is built even while the bag opens.
    ``Reader.messages`` of this reader yields nothing: read it with :func:`messages`.
    """

    @property  # type: ignore[override]
    def chunk_infos(self) -> ChunkInfos:
        return self._chunk_infos

    @chunk_infos.setter
    def chunk_infos(self, value: list[Any]) -> None:
        """rosbags sets ``[]`` (init, close) or the list of what :meth:`read_chunk_info` returned (open)."""
        if not hasattr(self, "_chunk_infos"):
            self._chunk_infos = ChunkInfos()
        if not value:
            self._chunk_infos.clear()
        elif any(v is not _STORED for v in value) or len(value) != len(self._chunk_infos):
            raise TypeError("LeanIndexReader: chunk infos come from read_chunk_info")

    @property  # type: ignore[override]
    def chunks(self) -> Chunks:
        return self._chunks

    @chunks.setter
    def chunks(self, value: dict[int, Chunk]) -> None:
        """rosbags sets ``{}`` and then adds each chunk header as it reads it."""
        if value:
            raise TypeError("LeanIndexReader: chunk headers are added one by one")
        self._chunks = Chunks()

    def open(self) -> None:
        self._counts: dict[int, int] = {}
        self._chunk_infos = ChunkInfos()
        super().open()
        self.connections = [Connection(*c[0:5], self._counts.get(c.id, 0), *c[6:]) for c in self.connections]

    def read_chunk_info(self) -> Any:
        self._chunk_infos.append(super().read_chunk_info())  # rosbags' own parsing and checks of the record
        return _STORED

    def read_index_data(self, pos: int, indexes: dict[int, list[Any]]) -> None:
        scratch: dict[int, list[Any]] = defaultdict(list)
        super().read_index_data(pos, scratch)  # rosbags' own parsing and checks of the record
        for cid, entries in scratch.items():
            indexes[cid]  # noqa: B018 - the connection has messages (a defaultdict entry)
            self._counts[cid] = self._counts.get(cid, 0) + len(entries)


def read(reader: Any, connections: Collection[Connection]) -> Iterator[tuple[Connection, int, Any]]:
    """The messages of ``connections`` in time order: chunk by chunk for one ROS1 bag, else rosbags' own."""
    bag = chunked_reader(reader)
    return messages(bag, connections) if bag is not None else reader.messages(connections=connections)


def chunked_reader(reader: Any) -> Ros1Reader | None:
    """The rosbags ROS1 reader behind an ``AnyReader`` of one bag whose index this module can walk, else ``None``."""
    readers: list[Any] = list(getattr(reader, "readers", []))
    if len(readers) != 1 or not isinstance(readers[0], Ros1Reader):
        return None
    bag = readers[0]
    if not all(hasattr(bag, name) for name in ("chunk_infos", "chunks", "bio")):
        return None  # another rosbags layout: the caller falls back to Reader.messages
    return bag


def messages(bag: Ros1Reader, connections: Collection[Connection]) -> Iterator[tuple[Connection, int, memoryview]]:
    """``(connection, bag ns, raw)`` of the given connections, in time order; every chunk decompressed once."""
    rank = {c.id: k for k, c in enumerate(connections)}
    known = {c.id for c in bag.connections}
    by_id = {c.id: c for c in connections}
    infos = sorted((i for i in bag.chunk_infos if any(cid in rank for cid in i.connection_counts)), key=lambda i: i.pos)
    later_start = [0] * len(infos)  # the earliest time any chunk from k on can hold
    low = 2**63 - 1
    for k in range(len(infos) - 1, -1, -1):
        low = min(low, infos[k].start_time)
        later_start[k] = low
    heap: list[tuple[int, int, int, int, memoryview]] = []
    serial = 0
    for k, info in enumerate(infos):
        while heap and heap[0][0] < later_start[k]:
            _t, _r, _s, cid, raw = heapq.heappop(heap)
            yield by_id[cid], _t, raw
        for cid, time, raw in _records(bag, info, rank, known):
            heapq.heappush(heap, (time, rank[cid], serial, cid, raw))
            serial += 1
    while heap:
        time, _r, _s, cid, raw = heapq.heappop(heap)
        yield by_id[cid], time, raw


def _records(bag: Ros1Reader, info: Any, wanted: Collection[int], known: Collection[int]) -> Iterator[tuple[int, int, memoryview]]:
    """``(connection id, time ns, raw)`` of the wanted connections' messages in one chunk, in file order.

    Every message must name a connection the bag lists, and each wanted
    connection must have as many messages as the chunk's index entry says.
    """
    pos = info.pos
    chunk = bag.chunks[pos]
    found = dict.fromkeys(wanted, 0)
    unpacked = getattr(getattr(bag, "path", None), "unpacked", None)

    def unpack(packed: bytes) -> bytes:
        if len(packed) != chunk.datasize:
            raise ValueError(f"chunk at byte {pos} is cut short: {len(packed)} of {chunk.datasize} bytes")
        return chunk.decompressor(packed)

    if unpacked is not None:  # a SourceFile: one pread, hashed on the way; its last chunks kept
        data = memoryview(unpacked(chunk.datapos, chunk.datasize, unpack))
    else:
        assert bag.bio is not None
        bag.bio.seek(chunk.datapos)
        data = memoryview(unpack(bag.bio.read(chunk.datasize)))
    off, end = 0, len(data)
    while off < end:
        head_len = _length(data, off, pos)
        fields = _fields(data[off + 4 : off + 4 + head_len], pos, off)
        off += 4 + head_len
        size = _length(data, off, pos)
        off += 4
        op = fields.get("op", b"")
        if op[:1] == bytes([_MSGDATA]):
            cid = _U32.unpack(_exact(fields, "conn", 4, pos, off))[0]
            if cid not in known:
                raise ValueError(f"chunk at byte {pos}: message record at chunk offset {off} names connection {cid}, "
                                 "which the bag does not list")
            if cid in wanted:
                found[cid] += 1
                sec, nsec = struct.unpack("<II", _exact(fields, "time", 8, pos, off))
                yield cid, sec * 10**9 + nsec, data[off : off + size]
        elif op[:1] != bytes([_CONNECTION]):
            raise ValueError(f"chunk at byte {pos}: unexpected record op {op!r} at chunk offset {off}")
        off += size
    for cid, count in found.items():
        if count != info.connection_counts.get(cid, 0):
            raise ValueError(f"chunk at byte {pos} holds {count} messages of connection {cid}; "
                             f"its index says {info.connection_counts.get(cid, 0)}")


def _length(data: memoryview, off: int, pos: int) -> int:
    """A uint32 length at ``off`` that must fit in the rest of the chunk."""
    if off + 4 > len(data):
        raise ValueError(f"chunk at byte {pos} ends inside a record length at chunk offset {off}")
    (size,) = _U32.unpack_from(data, off)
    if off + 4 + size > len(data):
        raise ValueError(f"chunk at byte {pos}: record of {size} bytes at chunk offset {off} runs past its end")
    return size


def _fields(head: memoryview, pos: int, off: int) -> dict[str, bytes]:
    """A record header's ``name=value`` fields."""
    out: dict[str, bytes] = {}
    i = 0
    while i < len(head):
        size = _length(head, i, pos)
        field = bytes(head[i + 4 : i + 4 + size])
        name, sep, value = field.partition(b"=")
        if not sep:
            raise ValueError(f"chunk at byte {pos}: header field without '=' at chunk offset {off + i}")
        out[name.decode("ascii", "replace")] = value
        i += 4 + size
    return out


def _exact(fields: dict[str, bytes], name: str, size: int, pos: int, off: int) -> bytes:
    value = fields.get(name, b"")
    if len(value) != size:
        raise ValueError(f"chunk at byte {pos}: message record at chunk offset {off} has no {size}-byte {name!r}")
    return value
