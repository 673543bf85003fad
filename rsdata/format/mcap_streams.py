"""The episode MCAP: topics, Foxglove schemas, and message (de)coding in one place.

Every channel uses a schema Foxglove Studio knows: ``foxglove.CompressedImage``
or ``foxglove.CompressedVideo`` for colour, ``foxglove.RawImage`` (16UC1) for
depth, ``foxglove.CameraCalibration`` per camera, ``foxglove.JointStates`` for
the arm, and JSON with a JSON Schema for IMU samples. Message ``sequence`` is
the frame index within its stream, so frame *i* is found by time and index.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.Event_pb2 import Event
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.schema import build_file_descriptor_set

from rsdata.format.chunking import MAIN_GROUP, GroupedWriter
from rsdata.format.records import CameraIntrinsics

PROFILE = ""  # not a ROS recording: protobuf + JSON channels
JOINTS_TOPIC = "/joints"
LABELS_TOPIC = "/labels"


def image_topic(stream: str) -> str:
    """Topic of the images of ``stream`` (``/color/image``, ``/depth/image``)."""
    return f"/{stream}/image"


def calibration_topic(stream: str) -> str:
    """Topic of the ``foxglove.CameraCalibration`` of ``stream``."""
    return f"/{stream}/calibration"


def imu_topic(sensor: str) -> str:
    """Topic of one IMU sensor (``/imu/accel``, ``/imu/gyro``)."""
    return f"/imu/{sensor}"


def frame_id(stream: str) -> str:
    """Coordinate frame name of a camera stream."""
    return f"{stream}_optical_frame"


IMU_JSON_SCHEMA = {
    "title": "rsdata.ImuSample",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "x": {"type": "number"},
        "y": {"type": "number"},
        "z": {"type": "number"},
    },
}


def chunk_group(topic: str, schema_name: str) -> str:
    """Raw image streams (depth, infrared) get chunks of their own; everything else shares."""
    return f"raw:{topic}" if schema_name == "foxglove.RawImage" else MAIN_GROUP


def stamp(ns: int) -> Timestamp:
    """A protobuf Timestamp from integer nanoseconds."""
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


class ChannelRegistry:
    """Registers each schema once and each topic once on an MCAP writer."""

    def __init__(self, writer: GroupedWriter, schemas: dict[str, int] | None = None) -> None:
        self._writer = writer
        self._schemas: dict[str, int] = dict(schemas or {})  # schema name -> id already written
        self.channels: dict[str, int] = {}

    def protobuf(self, topic: str, message_class: Any, metadata: dict[str, str] | None = None) -> int:
        """Register ``topic`` carrying ``message_class`` protobuf messages."""
        name = message_class.DESCRIPTOR.full_name
        if name not in self._schemas:
            data = build_file_descriptor_set(message_class).SerializeToString()
            self._schemas[name] = self._writer.register_schema(name=name, encoding="protobuf", data=data)
        return self._channel(topic, self._schemas[name], "protobuf", metadata, chunk_group(topic, name))

    def json(
        self, topic: str, schema: dict[str, Any], metadata: dict[str, str] | None = None, group: str = MAIN_GROUP
    ) -> int:
        """Register ``topic`` carrying JSON messages described by a JSON Schema (in ``group``'s chunks)."""
        name = schema["title"]
        if name not in self._schemas:
            data = json.dumps(schema).encode()
            self._schemas[name] = self._writer.register_schema(name=name, encoding="jsonschema", data=data)
        return self._channel(topic, self._schemas[name], "json", metadata, group)

    def _channel(
        self, topic: str, schema_id: int, encoding: str, metadata: dict[str, str] | None, group: str = MAIN_GROUP
    ) -> int:
        if topic not in self.channels:
            self.channels[topic] = self._writer.register_channel(
                group=group, topic=topic, message_encoding=encoding, schema_id=schema_id, metadata=metadata or {}
            )
        return self.channels[topic]


def color_message(stream: str, ns: int, data: bytes, codec: str) -> CompressedImage | CompressedVideo:
    """The Foxglove message of one encoded colour frame."""
    if codec == "h264":
        return CompressedVideo(timestamp=stamp(ns), frame_id=frame_id(stream), data=data, format="h264")
    return CompressedImage(timestamp=stamp(ns), frame_id=frame_id(stream), data=data, format=codec)


def color_message_class(codec: str) -> Any:
    """Schema class of the colour channel for ``codec``."""
    return CompressedVideo if codec == "h264" else CompressedImage


def raw_image_message(stream: str, ns: int, image: np.ndarray) -> RawImage:
    """A lossless ``foxglove.RawImage`` (16UC1 depth, mono8 infrared, rgb8)."""
    contiguous = np.ascontiguousarray(image)
    return RawImage(timestamp=stamp(ns), frame_id=frame_id(stream), width=int(image.shape[1]),
                    height=int(image.shape[0]), encoding=_raw_encoding(image), step=int(contiguous.strides[0]),
                    data=contiguous.tobytes())


def raw_image_bytes(stream: str, ns: int, image: np.ndarray) -> bytes:
    """``raw_image_message(...).SerializeToString()`` with the pixels copied once, not three times.

    Protobuf writes fields in number order (timestamp 1 … step 5, data 6,
    frame_id 7), so the bytes are the fields before ``data``, its tag and length,
    the pixels, then ``frame_id``: exactly what ``SerializeToString`` gives.
    """
    contiguous = np.ascontiguousarray(image)
    head = RawImage(timestamp=stamp(ns), width=int(image.shape[1]), height=int(image.shape[0]),
                    encoding=_raw_encoding(image), step=int(contiguous.strides[0])).SerializeToString()
    tail = RawImage(frame_id=frame_id(stream)).SerializeToString()
    pixels = contiguous.data.cast("B")
    return b"".join((head, _DATA_TAG, _varint(pixels.nbytes), pixels, tail))


_DATA_TAG = bytes([6 << 3 | 2])  # RawImage.data: field 6, length-delimited


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _raw_encoding(image: np.ndarray) -> str:
    if image.dtype == np.uint16:
        return "16UC1"
    return "rgb8" if image.ndim == 3 else "mono8"


def decode_raw_image(payload: bytes) -> np.ndarray:
    """Decode a serialised ``foxglove.RawImage`` back into a numpy array."""
    msg = RawImage()
    msg.ParseFromString(payload)
    dtype = {"16UC1": np.uint16, "mono16": np.uint16, "mono8": np.uint8, "rgb8": np.uint8}[msg.encoding]
    channels = 3 if msg.encoding == "rgb8" else 1
    row = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)
    pixels = row[:, : msg.width * channels * np.dtype(dtype).itemsize].copy().view(dtype)
    return pixels.reshape(msg.height, msg.width, channels) if channels == 3 else pixels.reshape(msg.height, msg.width)


def decode_color_payload(payload: bytes, codec: str) -> bytes:
    """The encoded image bytes inside a colour message."""
    msg = CompressedVideo() if codec == "h264" else CompressedImage()
    msg.ParseFromString(payload)
    return msg.data


def calibration_message(stream: str, ns: int, intr: CameraIntrinsics) -> CameraCalibration:
    """A ``foxglove.CameraCalibration`` from pinhole intrinsics."""
    k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return CameraCalibration(
        timestamp=stamp(ns),
        frame_id=frame_id(stream),
        width=intr.width,
        height=intr.height,
        distortion_model=intr.distortion_model,
        D=list(intr.coeffs),
        K=k,
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=p,
    )


def joint_states_message(
    ns: int, names: tuple[str, ...], position: np.ndarray, velocity: np.ndarray, effort: np.ndarray
) -> JointStates:
    """One ``foxglove.JointStates`` sample (NaN quantities are left unset)."""
    joints = []
    for j, name in enumerate(names):
        fields: dict[str, Any] = {"name": name}
        for key, values in (("position", position), ("velocity", velocity), ("effort", effort)):
            if not np.isnan(values[j]):
                fields[key] = float(values[j])
        joints.append(JointState(**fields))
    return JointStates(timestamp=stamp(ns), joints=joints)


def event_message(start_ns: int, end_ns: int, metadata: dict[str, str]) -> Event:
    """A ``foxglove.Event`` spanning ``start_ns..end_ns`` (a label segment on Foxglove's timeline)."""
    return Event(
        start_time=stamp(start_ns),
        end_time=stamp(end_ns),
        metadata=[KeyValuePair(key=k, value=v) for k, v in metadata.items()],
    )


def imu_payload(ns: int, xyz: np.ndarray) -> bytes:
    """One IMU sample as JSON matching :data:`IMU_JSON_SCHEMA`."""
    body = {
        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
        "x": float(xyz[0]),
        "y": float(xyz[1]),
        "z": float(xyz[2]),
    }
    return json.dumps(body).encode()
