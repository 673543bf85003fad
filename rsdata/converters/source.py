"""One open of a source file, shared by detection, every reader pass and the content hash.

:class:`SourceFile` opens the file once and hands out independent positional views
of that one descriptor. It satisfies rosbags' ``RPath`` protocol, so rosbags' ROS1
reader and its sqlite (``.db3``) VFS read through it instead of opening the path
again. :func:`hold` makes every reader of a path inside the block share one.

A source is a regular file or a folder (:func:`check_source`): devices, FIFOs and
sockets, or symlinks to them, are refused before anything reads them, and every
read through a view is bounded by the file's size, so a damaged length field
never asks for more bytes than the file holds.
"""

from __future__ import annotations

import hashlib
import io
import os
import stat
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from rsdata.converters.ros1_chunks import LeanIndexReader
from rsdata.errors import SourceError

_BLOCK = 1 << 20
_GAP = 1 << 20  # the longest gap before a read that hashing while reading fills in
_KEEP_CHUNKS, _KEEP_BYTES = 4, 32 << 20  # unpacked chunks a source keeps (see SourceFile.unpacked)
_HELD: dict[Path, SourceFile] = {}
_SPECIAL = ((stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"), (stat.S_ISFIFO, "FIFO"),
            (stat.S_ISSOCK, "socket"))


def check_source(path: Path) -> None:
    """Refuse a source that is not a regular file or a folder (symlinks are followed); a missing path passes."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise SourceError(f"cannot inspect source: {exc.strerror}", path) from exc
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return
    what = next((name for test, name in _SPECIAL if test(mode)), "special file")
    target = f" (a symlink to {os.path.realpath(path)})" if os.path.islink(path) else ""
    raise SourceError(f"not a regular file or folder but a {what}{target}: refused unread", path)


class _View(io.RawIOBase):
    """A read-only file object over the shared descriptor, with its own position."""

    def __init__(self, source: SourceFile) -> None:
        super().__init__()
        self._source, self._pos = source, 0  # holding the source keeps its descriptor open

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def read(self, size: int = -1) -> bytes:
        left = max(0, self._source.size - self._pos)
        size = left if size is None or size < 0 else min(size, left)  # never more than the file holds
        data = os.pread(self._source.fileno(), size, self._pos) if size else b""
        self._source.saw(self._pos, data)
        self._pos += len(data)
        return data

    def readinto(self, buffer: Any) -> int:
        data = self.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        self._pos = {os.SEEK_SET: 0, os.SEEK_CUR: self._pos, os.SEEK_END: self._source.size}[whence] + offset
        return self._pos

    def tell(self) -> int:
        return self._pos


class _Bounded(io.BufferedReader):
    """A buffered view whose ``read(n)`` asks for at most the bytes left in the file.

    ``BufferedReader.read(n)`` allocates ``n`` bytes up front, so a damaged uint32
    length would otherwise cost a 4 GiB allocation before the short read is noticed.
    """

    def __init__(self, view: _View, size: int) -> None:
        super().__init__(view, 1 << 16)
        self._size = size

    def read(self, size: int | None = -1) -> bytes:
        if size is not None and size > 0:
            size = min(size, max(0, self._size - self.tell()))
            if size == 0:
                return b""
        return super().read(size)


_TYPESTORES: OrderedDict[tuple[Any, ...], Any] = OrderedDict()  # message definitions -> typestore built from them
_TYPESTORE_CACHE = 16
_TYPESTORE_LOCK = threading.Lock()


class _NoEnter:
    """Stands in for the reader's exit stack while rosbags builds a typestore for readers already entered."""

    @staticmethod
    def enter_context(context: Any) -> Any:
        return context


class CachedTypesReader(AnyReader):
    """rosbags' ``AnyReader`` that reuses the typestore of earlier recordings with the same message definitions.

    ``AnyReader`` parses every embedded definition and compiles every deserialiser
    afresh for each file: ~40 ms a bag, more than reading a short episode. Bags
    from one recorder share their definitions, so the typestore rosbags built (and
    checked against the connections' digests) for the first one serves the rest.
    """

    def __init__(self, paths: Any, *, default_typestore: Any = None) -> None:
        super().__init__(paths, default_typestore=default_typestore)
        if not self.is2:  # ROS1 bags: read chunk by chunk, no per-message index kept
            self.readers = [LeanIndexReader(x) for x in paths]

    def _open(self) -> None:
        assert self.stack is not None
        for reader in self.readers:
            self.stack.enter_context(reader)
        connections = [c for r in self.readers for c in r.connections]
        key = (self.is2, tuple(sorted({(c.msgtype, str(c.msgdef.format), c.msgdef.data, c.digest) for c in connections})))
        with _TYPESTORE_LOCK:
            cached = _TYPESTORES.get(key)
            if cached is not None:
                _TYPESTORES.move_to_end(key)
        if cached is not None:
            self.connections, self.typestore = connections, cached
            return
        stack, self.stack = self.stack, _NoEnter()  # type: ignore[assignment]
        try:
            super()._open()  # rosbags' own parsing and digest checks, the readers already entered
        finally:
            self.stack = stack
        with _TYPESTORE_LOCK:
            _TYPESTORES[key] = self.typestore
            while len(_TYPESTORES) > _TYPESTORE_CACHE:
                _TYPESTORES.popitem(last=False)


class SourceFile:
    """A source file opened at most once while it is in use (reopened only after :meth:`close`)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._fd: int | None = None
        self._size = 0
        self._close: weakref.finalize | None = None
        self._digest: str | None = None
        self._hash = hashlib.sha256()
        self._hashed = 0  # the content hash covers bytes [0, _hashed)
        self._lock = threading.Lock()
        self._reader: AnyReader | None = None
        self._unpacked: OrderedDict[tuple[int, int], bytes] = OrderedDict()
        self._unpacked_bytes = 0

    def fileno(self) -> int:
        """The one descriptor, opened on first use."""
        if self._fd is None:
            check_source(self.path)
            fd = os.open(self.path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO swapped in must not block the open
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                os.close(fd)
                raise SourceError("not a regular file: refused unread", self.path)
            self._fd, self._size = fd, os.fstat(fd).st_size
            self._close = weakref.finalize(self, os.close, self._fd)
        return self._fd

    @property
    def size(self) -> int:
        """The size when the file was opened: a source is read as it was then."""
        self.fileno()
        return self._size

    def head(self, size: int) -> bytes:
        """The first ``size`` bytes (magic numbers for detection)."""
        return os.pread(self.fileno(), size, 0)

    def pread(self, offset: int, size: int) -> bytes:
        """``size`` bytes at ``offset`` (fewer at the end of the file), hashed on the way when they continue the hash."""
        data = os.pread(self.fileno(), max(0, min(size, self._size - offset)), offset)
        self.saw(offset, data)
        return data

    def unpacked(self, offset: int, size: int, unpack: Callable[[bytes], bytes]) -> bytes:
        """``unpack`` of the ``size`` bytes at ``offset``; the last few results are kept.

        Opening a bag reads its first chunks for the static topics and each
        stream's first metadata, and the frame pass reads them again: for a short
        recording that was every chunk decompressed twice or three times. At most
        ``_KEEP_CHUNKS`` results and ``_KEEP_BYTES`` bytes are kept, until :meth:`close`.
        """
        key = (offset, size)
        with self._lock:
            kept = self._unpacked.get(key)
            if kept is not None:
                self._unpacked.move_to_end(key)
                return kept
        data = unpack(self.pread(offset, size))
        if len(data) > _KEEP_BYTES:
            return data
        with self._lock:
            if key not in self._unpacked:
                self._unpacked[key] = data
                self._unpacked_bytes += len(data)
            while len(self._unpacked) > _KEEP_CHUNKS or self._unpacked_bytes > _KEEP_BYTES:
                self._unpacked_bytes -= len(self._unpacked.popitem(last=False)[1])
        return data

    def saw(self, offset: int, data: bytes) -> None:
        """Hash while reading: bytes a reader got at ``offset`` extend the content hash when they continue it.

        Readers go through a file mostly in order (a bag's chunks, a video's
        packets); a short gap before a read (a bag's per-chunk index records) is
        read and hashed here, a long jump (to an index at the end) is left for
        :meth:`sha256` to finish.
        """
        end = offset + len(data)
        if end <= self._hashed or offset > self._hashed + _GAP or self._digest is not None:
            return
        with self._lock:
            if offset > self._hashed:
                gap = os.pread(self.fileno(), offset - self._hashed, self._hashed)
                if len(gap) != offset - self._hashed:
                    return
                self._hash.update(gap)
                self._hashed = offset
            if offset <= self._hashed < end:
                self._hash.update(memoryview(data)[self._hashed - offset :])
                self._hashed = end

    def sha256(self) -> str:
        """Hex sha256 of the content: what reading has hashed so far, then the rest (computed once)."""
        with self._lock:
            if self._digest is None:
                while block := os.pread(self.fileno(), min(_BLOCK, max(0, self._size - self._hashed)), self._hashed):
                    self._hash.update(block)
                    self._hashed += len(block)
                self._digest = self._hash.hexdigest()
        return self._digest

    def reader(self) -> AnyReader:
        """An open rosbags ``AnyReader`` over this file, created once and kept until :meth:`close`."""
        if self._reader is None:
            reader = CachedTypesReader([self], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
            self._reader = reader
        return self._reader

    def close(self) -> None:
        """Close the reader and the descriptor; a later use opens the file again."""
        reader, self._reader = self._reader, None
        with self._lock:
            self._unpacked.clear()
            self._unpacked_bytes = 0
        if reader is not None:
            reader.close()
        if self._close is not None:
            self._close()
        self._fd, self._close = None, None
        if self._digest is None:  # a partial hash does not outlive the open it was read through
            self._hash, self._hashed = hashlib.sha256(), 0

    # rosbags' RPath protocol (and what its readers ask of a path)
    def open(self, mode: str = "rb", *_args: Any, **_kwargs: Any) -> io.BufferedReader:
        if mode != "rb":
            raise ValueError(f"{self.path}: a source is opened read-only in binary mode")
        return _Bounded(_View(self), self.size)

    def exists(self) -> bool:
        return self.path.exists()

    def is_dir(self) -> bool:
        return False

    def stat(self, *, follow_symlinks: bool = True) -> os.stat_result:
        return os.fstat(self.fileno())

    def read_text(self, encoding: str | None = None) -> str:
        return self.open().read().decode(encoding or "utf-8")

    def __truediv__(self, key: str) -> Path:
        return self.path / key

    @property
    def suffix(self) -> str:
        return self.path.suffix

    def __fspath__(self) -> str:
        return str(self.path)

    def __str__(self) -> str:
        return str(self.path)


def describe(exc: BaseException, limit: int = 240) -> str:
    """A third-party exception as one line: its type and its message with line breaks folded (for located errors)."""
    text = " ".join(str(exc).split())
    if len(text) > limit:
        text = text[: limit - 1] + "…"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def source_file(path: Path | SourceFile) -> SourceFile:
    """The held :class:`SourceFile` of ``path`` (see :func:`hold`), else a new one."""
    if isinstance(path, SourceFile):
        return path
    return _HELD.get(Path(path).resolve()) or SourceFile(Path(path))


@contextmanager
def hold(path: Path) -> Iterator[SourceFile | None]:
    """Share one open of the file ``path`` among all its readers inside the block; close it after.

    Yields ``None`` for a folder (each of its files is opened by its own reader).
    """
    key = Path(path).resolve()
    if key in _HELD or not key.is_file():
        yield _HELD.get(key)
        return
    held = _HELD[key] = SourceFile(Path(path))
    try:
        yield held
    finally:
        del _HELD[key]
        held.close()
