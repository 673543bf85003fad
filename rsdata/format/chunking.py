"""Chunk grouping for episode MCAPs: colour (with the small streams) and depth in separate chunks.

The mcap writer puts every message into one running chunk, so a colour frame
would share its chunk with ~600 kB raw depth frames and reading a colour clip
would decompress all that depth. :class:`GroupedWriter` buffers each group's
messages and writes them as chunks of their own (``Writer.flush()`` closes a
chunk), so a reader of one stream decompresses only that stream's chunks. Within
a group messages stay in time order; chunks of different groups overlap in
time, which MCAP readers merge by log time.
"""

from __future__ import annotations

from typing import Any

from mcap.writer import Writer as McapWriter

DEPTH_GROUP = "depth"
MAIN_GROUP = "main"


class GroupedWriter:
    """An ``mcap.writer.Writer`` front that keeps each group's messages in chunks of its own."""

    def __init__(self, writer: McapWriter, chunk_size: int) -> None:
        self.writer = writer
        self._chunk_size = chunk_size
        self._group_of: dict[int, str] = {}
        self._pending: dict[str, list[dict[str, Any]]] = {}
        self._bytes: dict[str, int] = {}

    def register_schema(self, **kwargs: Any) -> int:
        return self.writer.register_schema(**kwargs)

    def register_channel(self, group: str = MAIN_GROUP, **kwargs: Any) -> int:
        """Register a channel whose messages go to ``group``'s chunks."""
        channel = self.writer.register_channel(**kwargs)
        self._group_of[channel] = group
        return channel

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        group = self._group_of.get(channel_id, MAIN_GROUP)
        pending = self._pending.setdefault(group, [])
        pending.append({"channel_id": channel_id, "log_time": log_time, "data": data, "publish_time": publish_time,
                        "sequence": sequence})
        self._bytes[group] = self._bytes.get(group, 0) + len(data)
        if self._bytes[group] >= self._chunk_size:
            self._write(group)

    def _write(self, group: str) -> None:
        for message in self._pending.pop(group, []):
            self.writer.add_message(**message)
        self._bytes[group] = 0
        self.writer.flush()  # closes the chunk: the next group starts a fresh one

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.writer.add_metadata(name, data)

    def finish(self) -> None:
        """Write what every group still holds, then the summary."""
        for group in list(self._pending):
            self._write(group)
        self.writer.finish()
