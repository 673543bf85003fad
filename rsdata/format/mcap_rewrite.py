"""Rewrite an episode MCAP into a new revision: drop some topics, merge new samples in by time.

Used when a committed episode gains data (an arm log, labels): the new revision's
MCAP holds every old message except the replaced topics, with the new messages
interleaved in log-time order, so chunks stay short in time.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from rsdata import __version__
from rsdata.errors import DatasetError
from rsdata.format import mcap_streams
from rsdata.format.chunking import GroupedWriter
from rsdata.format.episode_writer import CHUNK_SIZE, SideStreams

AddStreams = Callable[[mcap_streams.ChannelRegistry, SideStreams], None]


def rewrite_mcap(old: Path, new: Path, drop_topics: set[str], add: AddStreams) -> None:
    """Copy ``old`` to ``new`` without ``drop_topics``; ``add`` registers and queues new samples."""
    with old.open("rb") as src, new.open("wb") as dst:
        reader = make_reader(src)
        summary = reader.get_summary()
        if summary is None:
            raise DatasetError("episode MCAP has no summary", old)
        raw = McapWriter(dst, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        raw.start(profile=mcap_streams.PROFILE, library=f"rsdata {__version__}")
        writer = GroupedWriter(raw, CHUNK_SIZE)
        schema_ids = {
            sid: writer.register_schema(name=s.name, encoding=s.encoding, data=s.data) for sid, s in summary.schemas.items()
        }
        channel_ids = {
            cid: writer.register_channel(
                group=mcap_streams.chunk_group(ch.topic, summary.schemas[ch.schema_id].name if ch.schema_id else ""),
                topic=ch.topic,
                message_encoding=ch.message_encoding,
                schema_id=schema_ids.get(ch.schema_id, 0),
                metadata=dict(ch.metadata),
            )
            for cid, ch in summary.channels.items()
            if ch.topic not in drop_topics
        }
        channels = mcap_streams.ChannelRegistry(writer, {s.name: schema_ids[sid] for sid, s in summary.schemas.items()})
        side = SideStreams(writer)
        add(channels, side)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.id not in channel_ids:
                continue
            side.write_until(message.log_time)
            writer.add_message(
                channel_id=channel_ids[channel.id],
                log_time=message.log_time,
                publish_time=message.publish_time,
                sequence=message.sequence,
                data=message.data,
            )
        side.write_until(None)
        for meta in reader.iter_metadata():
            writer.add_metadata(meta.name, dict(meta.metadata))
        writer.finish()
