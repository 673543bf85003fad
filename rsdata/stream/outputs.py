"""Where ``rsdata stream`` writes as it goes: an MCAP (colour, attention, commands, graph) and an overlay MP4."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import av
import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.Event_pb2 import Event
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from rsdata.format import mcap_streams
from rsdata.format.chunking import GroupedWriter
from rsdata.format.codecs import encode_still
from rsdata.graph.mcap import SCHEMA as GRAPH_SCHEMA

COLOR, ATTENTION, COMMANDS, GRAPH = "/color/image", "/attention/image", "/commands", "/graph"
CHUNK_SIZE = 1024 * 1024


class McapOut:
    """Streams the four topics into one MCAP, message by message, in time order."""

    def __init__(self, path: Path, source: str) -> None:
        from rsdata import __version__

        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "wb")  # noqa: SIM115 - closed in close()
        raw = McapWriter(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        raw.start(profile=mcap_streams.PROFILE, library=f"rsdata {__version__}")
        self.writer = GroupedWriter(raw, CHUNK_SIZE)
        channels = mcap_streams.ChannelRegistry(self.writer)
        self._ids = {COLOR: channels.protobuf(COLOR, CompressedImage, {"stream": "color", "source": source}),
                     ATTENTION: channels.protobuf(ATTENTION, CompressedImage, {"stream": "attention"}),
                     COMMANDS: channels.protobuf(COMMANDS, Event, {"provenance": "predicted"}),
                     GRAPH: channels.json(GRAPH, GRAPH_SCHEMA)}
        self._seq = dict.fromkeys(self._ids, 0)

    def _add(self, topic: str, ns: int, data: bytes) -> None:
        self.writer.add_message(self._ids[topic], ns, data, ns, self._seq[topic])
        self._seq[topic] += 1

    def color(self, ns: int, rgb: np.ndarray, topic: str = COLOR) -> None:
        """One JPEG frame on ``topic`` (colour or attention overlay)."""
        stream = "color" if topic == COLOR else "attention"
        message = mcap_streams.color_message(stream, ns, encode_still(rgb, "jpeg"), "jpeg")
        self._add(topic, ns, message.SerializeToString())

    def command(self, start_ns: int, end_ns: int, metadata: dict[str, str], graph: dict[str, Any]) -> None:
        """The command's Event spanning its clip and the graph state after merging it."""
        self._add(COMMANDS, end_ns, mcap_streams.event_message(start_ns, end_ns, metadata).SerializeToString())
        self._add(GRAPH, end_ns, json.dumps(graph).encode())

    def close(self) -> None:
        self.writer.finish()
        self._file.close()


class VideoOut:
    """An H.264 MP4 of the frames with the latest command (and attention, when a frame has it) drawn on."""

    def __init__(self, path: Path, fps: float = 30.0) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._container = av.open(str(path), "w")
        self._fps = max(1, round(fps))
        self._stream: Any = None
        self.frames = 0

    def frame(self, rgb: np.ndarray, text: str) -> None:
        if self._stream is None:
            self._stream = self._container.add_stream("libx264", rate=self._fps)
            h, w = (d - d % 2 for d in rgb.shape[:2])  # yuv420p needs even sizes
            self._stream.height, self._stream.width, self._stream.pix_fmt = h, w, "yuv420p"
        h, w = self._stream.height, self._stream.width
        image = np.ascontiguousarray(rgb[:h, :w])
        if text:
            scale = max(0.3, w / 900)
            cv2.putText(image, text, (4, h - 6), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(image, text, (4, h - 6), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
        for packet in self._stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self._stream is not None:
            for packet in self._stream.encode(None):
                self._container.mux(packet)
        self._container.close()
