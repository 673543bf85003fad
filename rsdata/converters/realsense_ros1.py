"""RealSense ROS1 bags (librealsense file_version 2, 3 and 4), read with rosbags.

librealsense writes one topic family per stream
(``/device_0/sensor_N/<Type>_<i>/{image/data,image/metadata,info,info/camera_info}``),
options as ``/device_0/sensor_N/option/<Name>/value`` and device info as
``diagnostic_msgs/KeyValue``. file_version 4 appends 4 bytes (a float32 depth
scale) to every ``sensor_msgs/Image``, which generic deserialisation rejects, so
images are parsed by :func:`parse_image`; everything else goes through rosbags.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Reader, ReaderError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rsdata.converters import profiles
from rsdata.errors import SourceError
from rsdata.format.layout import sanitize_episode_id
from rsdata.format.records import EPOCH_2000_NS, CameraIntrinsics, Frame, ImuSamples, Recording, StreamSpec

KIND = "realsense-ros1"
BAG_MAGIC = b"#ROSBAG V2.0\n"

_TOPIC = re.compile(
    r"^/device_(?P<dev>\d+)/sensor_(?P<sensor>\d+)/(?P<type>[A-Za-z]+)_(?P<idx>\d+)/(?P<what>image/data|image/metadata|"
    r"imu/data|imu/metadata|info|info/camera_info)$"
)
# What rosbags and struct raise on a damaged bag; turned into a located SourceError.
_DAMAGE = (ReaderError, struct.error, AssertionError, ValueError, KeyError, IndexError, EOFError, OSError)
_OPTION = re.compile(r"^/device_\d+/sensor_\d+/option/(?P<name>[^/]+)/value$")


def detect(path: Path) -> bool:
    """A ROS1 bag whose index names librealsense's ``/device_0/`` topics."""
    if not path.is_file() or path.suffix.lower() != ".bag":
        return False
    with path.open("rb") as handle:
        if handle.read(len(BAG_MAGIC)) != BAG_MAGIC:
            return False
    try:
        with Reader(path) as reader:
            return any(c.topic.startswith("/device_0/") for c in reader.connections)
    except Exception:  # noqa: BLE001 - a damaged bag: let open_recording explain what is wrong
        return True


@dataclass
class ParsedImage:
    """A ``sensor_msgs/Image`` split into fields without copying the pixels."""

    seq: int
    stamp_ns: int
    height: int
    width: int
    encoding: str
    step: int
    data: memoryview
    trailing: bytes


def parse_image(raw: bytes | memoryview) -> ParsedImage:
    """Parse ROS1 ``sensor_msgs/Image`` bytes, tolerating librealsense v4's 4 trailing bytes."""
    view = memoryview(raw)
    seq, sec, nsec, flen = struct.unpack_from("<IIII", view, 0)
    off = 16 + flen
    height, width, elen = struct.unpack_from("<III", view, off)
    off += 12
    encoding = bytes(view[off : off + elen]).decode("ascii", "replace")
    off += elen
    _bigendian, step, dlen = struct.unpack_from("<BII", view, off)
    off += 9
    trailing = len(view) - off - dlen
    if trailing not in (0, 4) or dlen != step * height:
        raise ValueError(f"image of {len(view)} bytes declares {dlen} data bytes ({height} rows of {step})")
    return ParsedImage(seq, sec * 10**9 + nsec, height, width, encoding, step, view[off : off + dlen], bytes(view[off + dlen :]))


def image_array(img: ParsedImage) -> np.ndarray:
    """Pixels of a parsed image: RGB uint8, depth uint16 or mono uint8."""
    enc = img.encoding.lower()
    if enc in ("mono16", "16uc1", "z16", "y16"):
        rows = np.frombuffer(img.data, np.uint8).reshape(img.height, img.step)[:, : img.width * 2]
        return rows.copy().view(np.uint16).reshape(img.height, img.width)
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "y8": 1}.get(enc)
    if channels is None:
        raise ValueError(f"unsupported image encoding {img.encoding!r}")
    rows = np.frombuffer(img.data, np.uint8).reshape(img.height, img.step)[:, : img.width * channels]
    pixels = rows.reshape(img.height, img.width, channels) if channels > 1 else rows.reshape(img.height, img.width)
    if enc.startswith("bgr"):
        pixels = pixels[:, :, 2::-1]
    elif channels == 4:
        pixels = pixels[:, :, :3]
    return np.ascontiguousarray(pixels)


def stream_name(sensor_type: str, index: int, kind: str) -> str:
    """``Color_0`` → ``color``; ``Infrared_1`` → ``infrared_1``."""
    if kind in ("color", "depth") and index == 0:
        return kind
    return f"{sensor_type.lower()}_{index}" if kind == "infrared" else kind


@dataclass
class _Topic:
    stream: str
    kind: str
    what: str


@dataclass
class _Pending:
    frame: Frame
    bag_ns: int
    meta: dict[str, str] = field(default_factory=dict)


class _Bag:
    """Everything read from the bag's static topics, plus the per-frame iterator."""

    def __init__(self, path: Path, profile: dict[str, Any]) -> None:
        self.path = path
        self.profile = profile
        self.typestore = get_typestore(Stores.ROS1_NOETIC)
        self.topics: dict[str, _Topic] = {}
        self.file_version = 0
        self.device: dict[str, str] = {}
        self.options: dict[str, float] = {}
        self.infos: dict[str, Any] = {}
        self.cameras: dict[str, Any] = {}
        self.epoch_offset: int | None = None

    def open(self) -> None:
        try:
            with Reader(self.path) as reader:
                types: dict[str, Any] = {}
                for conn in reader.connections:
                    if conn.msgdef.data:
                        types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
                    self._classify(conn.topic)
                self.typestore.register(types)
                static = [
                    c
                    for c in reader.connections
                    if c.topic in ("/file_version", "/device_0/info")
                    or _OPTION.match(c.topic)
                    or (c.topic in self.topics and self.topics[c.topic].what in ("info", "info/camera_info"))
                ]
                for conn, _t, raw in reader.messages(connections=static):
                    self._static(conn.topic, self.typestore.deserialize_ros1(raw, conn.msgtype))
                self.epoch_offset = self._probe_epoch_offset(reader)
        except _DAMAGE as exc:
            raise SourceError(f"cannot read ROS1 bag: {type(exc).__name__}: {exc}".rstrip(": "), self.path) from None

    def _probe_epoch_offset(self, reader: Reader) -> int | None:
        """Wall clock minus sensor clock, from the first image that has ``system_time`` metadata.

        Bags with relative (hardware-clock) stamps are put on the Unix epoch with one
        offset for all streams, so streams stay comparable and monotonic.
        """
        wanted = {t for t, v in self.topics.items() if v.what in ("image/data", "image/metadata")}
        conns = [c for c in reader.connections if c.topic in wanted]
        stamps: dict[str, tuple[int, int]] = {}
        key = self.profile["metadata"]["wall_clock_ms"]
        for n, (conn, bag_ns, raw) in enumerate(reader.messages(connections=conns)):
            topic = self.topics[conn.topic]
            if topic.what == "image/data":
                img = parse_image(raw)
                if img.stamp_ns >= EPOCH_2000_NS:
                    return None
                stamps[topic.stream] = (bag_ns, img.stamp_ns)
            elif topic.stream in stamps and stamps[topic.stream][0] == bag_ns:
                kv = self.typestore.deserialize_ros1(raw, conn.msgtype)
                if kv.key == key and (wall := _ms_to_ns(kv.value)) is not None:
                    return wall - stamps[topic.stream][1]
            if n > 500:
                break
        return None

    def _classify(self, topic: str) -> None:
        m = _TOPIC.match(topic)
        if m is None:
            return
        kind = self.profile["stream_kinds"].get(m["type"])
        if kind is None:
            return
        self.topics[topic] = _Topic(stream_name(m["type"], int(m["idx"]), kind), kind, m["what"])

    def _static(self, topic: str, msg: Any) -> None:
        if topic == "/file_version":
            self.file_version = int(msg.data)
        elif topic == "/device_0/info":
            self.device[msg.key] = msg.value
        elif (opt := _OPTION.match(topic)) is not None:
            self.options[opt["name"]] = float(msg.data)
        elif self.topics[topic].what == "info":
            self.infos[self.topics[topic].stream] = msg
        else:
            self.cameras[self.topics[topic].stream] = msg

    def depth_scale(self) -> float:
        for name in self.profile["options"]["depth_units"]:
            if name in self.options:
                return self.options[name]
        return float(self.profile["options"]["default_depth_units"])

    def streams(self) -> tuple[StreamSpec, ...]:
        specs = []
        for stream, cam in self.cameras.items():
            kind = next(t.kind for t in self.topics.values() if t.stream == stream)
            info = self.infos.get(stream)
            k = [float(v) for v in cam.K]
            intr = CameraIntrinsics(
                int(cam.width), int(cam.height), k[0], k[4], k[2], k[5], cam.distortion_model, tuple(float(d) for d in cam.D)
            )
            specs.append(
                StreamSpec(
                    name=stream,
                    kind=kind,
                    width=int(cam.width),
                    height=int(cam.height),
                    fps=float(info.fps) if info is not None else None,
                    encoding=info.encoding if info is not None else "",
                    intrinsics=intr,
                    depth_scale=self.depth_scale() if kind == "depth" else None,
                )
            )
        return tuple(sorted(specs, key=lambda s: (s.kind != "color", s.kind != "depth", s.name)))

    def frames(self) -> Iterator[Frame]:
        image_topics = {t for t, v in self.topics.items() if v.what in ("image/data", "image/metadata")}
        pending: dict[str, _Pending] = {}
        index = 0
        try:
            with Reader(self.path) as reader:
                conns = [c for c in reader.connections if c.topic in image_topics]
                for index, (conn, bag_ns, raw) in enumerate(reader.messages(connections=conns)):
                    yield from self._flush(pending, before=bag_ns)
                    topic = self.topics[conn.topic]
                    if topic.what == "image/metadata":
                        held = pending.get(topic.stream)
                        if held is not None and held.bag_ns == bag_ns:
                            kv = self.typestore.deserialize_ros1(raw, conn.msgtype)
                            held.meta[kv.key] = kv.value
                        continue
                    pending[topic.stream] = _Pending(self._frame(topic, raw, bag_ns, index), bag_ns)
                yield from self._flush(pending, before=None)
        except _DAMAGE as exc:
            raise SourceError(f"bag is damaged: {type(exc).__name__}: {exc}".rstrip(": "), self.path, f"message {index}") from None

    def _frame(self, topic: _Topic, raw: bytes, bag_ns: int, index: int) -> Frame:
        try:
            img = parse_image(raw)
            pixels = image_array(img)
        except (ValueError, struct.error) as exc:
            raise SourceError(f"{topic.stream} image does not parse: {exc}", self.path, f"message {index}") from None
        return Frame(topic.stream, bag_ns, pixels, img.seq, img.stamp_ns)

    def _flush(self, pending: dict[str, _Pending], before: int | None) -> Iterator[Frame]:
        ready = [p for p in pending.values() if before is None or p.bag_ns < before]
        for held in sorted(ready, key=lambda p: p.bag_ns):
            del pending[held.frame.stream]
            yield self._finish(held)

    def _finish(self, held: _Pending) -> Frame:
        """Give a frame its wall-clock time and device counter from its metadata."""
        frame, meta = held.frame, held.meta
        keys = self.profile["metadata"]
        counter = _int(meta.get(keys["frame_counter"]))
        sensor = frame.sensor_timestamp_ns or 0
        if sensor >= EPOCH_2000_NS:
            stamp = sensor
        elif self.epoch_offset is not None and sensor:
            stamp = sensor + self.epoch_offset
        else:
            stamp = held.bag_ns
        return Frame(frame.stream, stamp, frame.image, counter if counter is not None else frame.frame_counter, frame.sensor_timestamp_ns)

    def imu(self) -> tuple[ImuSamples, ...]:
        """Accel and gyro samples at their own rates, on the same clock as the frames."""
        imu_topics = {t: v for t, v in self.topics.items() if v.what == "imu/data"}
        if not imu_topics:
            return ()
        data: dict[str, tuple[list[int], list[tuple[float, float, float]]]] = {}
        try:
            with Reader(self.path) as reader:
                conns = [c for c in reader.connections if c.topic in imu_topics]
                for conn, bag_ns, raw in reader.messages(connections=conns):
                    topic = imu_topics[conn.topic]
                    msg = self.typestore.deserialize_ros1(raw, conn.msgtype)
                    vec = msg.linear_acceleration if topic.kind == "accel" else msg.angular_velocity
                    stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                    if stamp < EPOCH_2000_NS and self.epoch_offset is not None:
                        stamp += self.epoch_offset
                    times, values = data.setdefault(topic.stream, ([], []))
                    times.append(stamp or bag_ns)
                    values.append((vec.x, vec.y, vec.z))
        except _DAMAGE as exc:
            raise SourceError(f"IMU messages are damaged: {type(exc).__name__}: {exc}".rstrip(": "), self.path) from None
        return tuple(
            ImuSamples(name, np.asarray(t, np.int64), np.asarray(v, np.float64).reshape(-1, 3)) for name, (t, v) in data.items()
        )


def _int(value: str | None) -> int | None:
    try:
        return int(value) if value is not None else None
    except ValueError:
        return None


def _ms_to_ns(value: str | None) -> int | None:
    """Exact decimal milliseconds (``1534232519732.935547``) to integer nanoseconds."""
    if value is None:
        return None
    try:
        return int(Decimal(value) * 1_000_000)
    except InvalidOperation:
        return None


def open_recording(path: Path, profile: str | None = None) -> Recording:
    """Open a librealsense ROS1 bag as a :class:`Recording`."""
    bag = _Bag(path, profiles.load(profile or "realsense", section="realsense"))
    bag.open()
    streams = bag.streams()
    if not streams:
        raise SourceError("no RealSense image streams (no /device_0/sensor_N/<Type>_N/info/camera_info)", path)
    recording = Recording(
        source=path,
        kind=KIND,
        episode=sanitize_episode_id(path.stem),
        streams=streams,
        frames=bag.frames,
        device=dict(bag.device),
        stream_metadata={"file_version": str(bag.file_version)},
    )
    recording.imu = bag.imu()
    return recording
