"""One reading layer for librealsense recordings of every generation (ROS1 ``.bag``, ROS2 ``.db3``).

librealsense writes one topic family per stream,
``/device_N/sensor_N/<Type>_<i>/{image/data[/compressed|/compressedDepth], image/metadata,
imu/data, imu/metadata, info, [info/|image/]camera_info}``, options as
``/device_N/sensor_N/option/<Name>/value`` and device info on ``/device_N/info``.
This module holds what both generations share: the topic map from the ``realsense``
profile, stream naming, time conversion, image decoding and the reading session
itself (one rosbags ``AnyReader`` over one open of the file, see
:mod:`rsdata.converters.source`). A :class:`Generation` supplies only what differs:
how a message becomes ``key -> value`` pairs, how an image message is parsed, and
which clock puts samples on the Unix epoch.

The source is read once. Opening reads only what the streams' specs need: the
static topics (file version, device and stream info, camera info, options; all
written at the start) and each stream's first metadata, which decompresses the
first chunk or two. Iterating the frames is the one pass over everything per
sample: images, their metadata and the IMU, in the reader's bag-time order.
Every metadata message of a sample carries its image's bag time, so a sample is
complete when the bag time moves on; IMU samples are gathered on the way (on disk past a block,
in the writer's scratch folder: rsdata.format.imu_spill) and filled into ``Recording.imu`` when the
frames are exhausted.
"""

from __future__ import annotations

import heapq
import re
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from rsdata.converters import profiles, ros1_chunks, ros1_plain
from rsdata.converters.profiles import RealSenseProfile
from rsdata.converters.source import CachedTypesReader, SourceFile, describe, source_file
from rsdata.errors import RsdataError, SourceError
from rsdata.format.imu_spill import ImuGather
from rsdata.format.layout import sanitize_episode_id
from rsdata.format.records import CameraIntrinsics, Frame, Recording, StreamSpec

_TOPIC = re.compile(r"^/device_\d+/sensor_(?P<sensor>\d+)/(?P<type>[A-Za-z]+)_(?P<idx>\d+)/(?P<leaf>.+)$")
_OPTION = re.compile(r"^/device_\d+/sensor_(?P<sensor>\d+)/option/(?P<name>[^/]+)/value$")
_SENSOR_INFO = re.compile(r"^/device_\d+/sensor_(?P<sensor>\d+)/info$")
IMAGE_LEAVES = ("image/data", "image/data/compressed", "image/data/compressedDepth")
SAMPLE_LEAVES = ("image/metadata", "imu/metadata", "imu/data")  # one or more messages per sample: the frame pass
_CAMERA_INFO = ("info/camera_info", "image/camera_info")  # sensor_msgs/CameraInfo (ROS1, ROS2)
_ENCODING = {"color": "rgb8", "depth": "16UC1", "infrared": "mono8"}  # what the decoded arrays hold
_DEPTH16 = ("mono16", "16uc1", "z16", "y16")
_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "y8": 1}
_PNG = b"\x89PNG\r\n\x1a\n"
_MODELS = {"Brown Conrady": "brown_conrady", "Inverse Brown Conrady": "inverse_brown_conrady",
           "Modified Brown Conrady": "modified_brown_conrady", "None": "none", "Ftheta": "ftheta",
           "Kannala Brandt4": "kannala_brandt4"}
_GRAY = {False: cv2.COLOR_RGB2GRAY, True: cv2.COLOR_BGR2GRAY}
_REORDER = 16  # frames buffered to emit a globally time-sorted sequence
_PROBE_GROUPS = 500  # metadata samples looked at, per stream, for one with a wall clock

Clock = Callable[[str, int, int, dict[str, str]], tuple[int, int]]  # (stream, header, bag, meta) -> wall, device
# What our own parsing of file bytes raises on damage (a mutated length, a short buffer, an undecodable image);
# anything else from our code is a bug and is not dressed up as damage.
DAMAGE = (ValueError, struct.error, cv2.error)


@dataclass(frozen=True)
class Topic:
    """One librealsense stream topic: its stream prefix, rsdata stream name and kind, and leaf."""

    prefix: str
    stream: str
    kind: str
    leaf: str


def stream_name(sensor_type: str, index: int, kind: str) -> str:
    """``Color_0`` → ``color``; ``Infrared_1`` → ``infrared_1``; ``Fisheye_0`` → ``fisheye_0``."""
    if kind in ("color", "depth") and index == 0:
        return kind
    return f"{sensor_type.lower()}_{index}" if kind == "infrared" else kind


def topic_map(topics: list[str], profile: RealSenseProfile) -> dict[str, Topic]:
    """Topics of streams whose sensor type the profile maps to a kind."""
    out: dict[str, Topic] = {}
    for topic in topics:
        m = _TOPIC.match(topic)
        if m is not None and (kind := profile.stream_kinds.get(m["type"])) is not None:
            prefix = topic[: -len(m["leaf"]) - 1]
            out[topic] = Topic(prefix, stream_name(m["type"], int(m["idx"]), kind), kind, m["leaf"])
    return out


def ms_to_ns(value: str | None, path: Path | None = None, where: str | None = None) -> int | None:
    """Exact decimal milliseconds (``1534232519732.935547``) to integer ns; ``None`` when absent.

    NaN, infinite and non-numeric times are a :class:`SourceError` located at ``where``.
    """
    if value is None or not value.strip():
        return None
    try:
        number = Decimal(value.strip())
    except InvalidOperation as exc:
        raise SourceError(f"time {value!r} ms is not a number", path, where) from exc
    if not number.is_finite():
        raise SourceError(f"time {value!r} ms is not finite", path, where)
    return int(number * 1_000_000)


# -- image decoding -----------------------------------------------------------------------------


def decode_raw(encoding: str, height: int, width: int, step: int, bigendian: bool, data: Any, kind: str) -> np.ndarray:
    """Pixels of a raw ``sensor_msgs/Image`` in the records' convention for ``kind``."""
    enc, buf = encoding.lower(), np.frombuffer(data, np.uint8)
    size = 2 if enc in _DEPTH16 else _CHANNELS.get(enc)
    if size is None:
        raise ValueError(f"unsupported image encoding {encoding!r}")
    if step < width * size or buf.size < height * step:
        raise ValueError(f"{encoding} image of {buf.size} bytes is short for {height} rows of {step} ({width} px)")
    rows = buf[: height * step].reshape(height, step)[:, : width * size]
    if enc in _DEPTH16:
        return conform(np.ascontiguousarray(rows).view(">u2" if bigendian else "<u2").astype(np.uint16, copy=False), kind)
    return conform(rows.reshape(height, width, size) if size > 1 else rows, kind, bgr=enc.startswith("bgr"))


def decode_compressed(fmt: str, data: Any, kind: str) -> np.ndarray:
    """Pixels of a ``sensor_msgs/CompressedImage`` (PNG/JPEG, or compressedDepth PNG)."""
    low, payload = fmt.lower(), bytes(data)
    if "compresseddepth" in low:
        payload = payload[12:] if payload[12:20] == _PNG else payload  # compressed_depth's 12-byte header
        if payload[:8] != _PNG:
            raise ValueError(f"unsupported compressedDepth payload (format {fmt!r})")
    img = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"undecodable {fmt!r} image")
    return conform(img, kind, bgr=img.ndim == 3 and not re.search(r"compressed\s+rgb", low))


def conform(img: np.ndarray, kind: str, bgr: bool = False) -> np.ndarray:
    """Depth: HxW uint16. Colour: HxWx3 RGB uint8 (mono is expanded). Infrared: HxW."""
    if kind == "depth":
        if img.dtype != np.uint16 or img.ndim != 2:
            raise ValueError(f"depth image is {img.dtype} with shape {img.shape}, expected HxW uint16")
        return np.ascontiguousarray(img)
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if kind == "infrared":
        return np.ascontiguousarray(img) if img.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(img), _GRAY[bgr])
    if img.dtype != np.uint8:
        raise ValueError(f"{kind} image is {img.dtype}, expected uint8")
    if img.ndim == 2 or bgr:  # OpenCV's conversions are ~10x faster than numpy's channel shuffles
        return cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_GRAY2RGB if img.ndim == 2 else cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(img)


# -- the reading session ------------------------------------------------------------------------


class Generation(Protocol):
    """What one generation of librealsense recordings does its own way."""

    KIND: str
    WHAT: str  # "ROS1 bag" / "rosbag2 recording", for errors

    def pairs(self, msg: Any) -> dict[str, str]:
        """``key -> value`` of a KeyValue, String (``k=v;``) or StreamInfo message."""

    def image(
        self, reader: AnyReader, conn: Any, raw: bytes, kind: str, place: tuple[Path, str]
    ) -> tuple[int, int | None, np.ndarray]:
        """Header stamp (ns), sequence number and decoded pixels of one image message (``place``: file, where)."""

    def clock(self, scan: Scan, reader: AnyReader, topics: dict[str, Topic]) -> Clock:
        """The function giving each sample its wall-clock and device times."""


@dataclass
class Scan:
    """What the pass over every non-image message collects."""

    path: Path
    profile: RealSenseProfile
    file_version: str = ""
    device: dict[str, str] = field(default_factory=dict)
    extra: dict[str, str] = field(default_factory=dict)
    options: dict[str, str] = field(default_factory=dict)  # "sensor_N.option.<Name>" -> value
    info: dict[str, dict[str, str]] = field(default_factory=dict)  # stream -> info and camera_info pairs
    cams: dict[str, Any] = field(default_factory=dict)  # stream -> first CameraInfo message
    meta: dict[tuple[str, int], dict[str, str]] = field(default_factory=dict)  # (stream, bag ns) -> metadata
    counts: dict[str, int] = field(default_factory=dict)  # messages seen per topic

    def add_meta(self, stream: str, bag_ns: int, pairs: dict[str, str], where: str) -> None:
        """Keep one sample's metadata; its times must be finite numbers."""
        self.meta.setdefault((stream, bag_ns), {}).update(self.checked(pairs, where))

    def checked(self, pairs: dict[str, str], where: str) -> dict[str, str]:
        """``pairs`` of one metadata message, once its wall-clock and device times are finite numbers."""
        for key in (self.profile.wall_clock_ms, self.profile.device_clock_ms):
            ms_to_ns(pairs.get(key), self.path, where)
        return pairs


def reader_for(path: Path | SourceFile) -> AnyReader:
    """The open reader of a file source (shared, see :func:`source_file`) or of a rosbag2 folder."""
    if isinstance(path, SourceFile) or Path(path).is_file():
        return source_file(path).reader()
    reader = CachedTypesReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    reader.open()
    return reader


def messages(reader: AnyReader, conns: list[Any], path: Path, what: str) -> Iterator[tuple[int, Any, int, bytes]]:
    """``(n, connection, bag ns, raw)`` in bag-time order; a damaged file becomes a located SourceError.

    A ROS1 bag is read chunk by chunk, each decompressed once (:mod:`rsdata.converters.ros1_chunks`).
    """
    it = ros1_chunks.read(reader, conns)
    n = 0
    while True:
        try:
            conn, bag_ns, raw = next(it)
        except StopIteration:
            return
        except Exception as exc:  # the library boundary: rosbags, sqlite, lz4/bz2 raise many kinds on damage
            raise SourceError(f"{what} is damaged: {describe(exc)}", path, f"message {n}") from exc
        yield n, conn, bag_ns, raw
        n += 1


def deserialize(reader: AnyReader, raw: bytes, msgtype: str, path: Path, where: str) -> Any:
    """rosbags' deserialiser on one message's bytes; whatever it raises on damage becomes a located SourceError."""
    try:
        return reader.deserialize(bytes(raw) if isinstance(raw, memoryview) else raw, msgtype)
    except Exception as exc:  # the library boundary: SerdeError, struct.error, IndexError, UnicodeDecodeError, ...
        raise SourceError(f"cannot read {msgtype} message ({len(raw)} bytes): {describe(exc)}", path, where) from exc


def _static(reader: AnyReader, topics: dict[str, Topic], gen: Generation, scan: Scan) -> None:
    """Every message that is not per sample: file version, device and stream info, camera info, options."""
    conns = [c for c in reader.connections if not (c.topic in topics and topics[c.topic].leaf in IMAGE_LEAVES + SAMPLE_LEAVES)]
    _read_into(scan, reader, conns, topics, gen)


def _probe(reader: AnyReader, topics: dict[str, Topic], gen: Generation, scan: Scan) -> None:
    """Each image stream's first metadata samples, up to the first with a wall clock (or ``_PROBE_GROUPS``).

    The specs (depth units, timestamp domain) and ROS1's epoch offset need them
    before the frame pass; reading stops as soon as they are known.
    """
    conns = [c for c in reader.connections if c.topic in topics and topics[c.topic].leaf == "image/metadata"]
    waiting = {topics[c.topic].stream for c in conns}
    last: dict[str, int] = {}
    groups: dict[str, int] = {}

    def wanted(conn: Any, bag_ns: int) -> bool:
        stream = topics[conn.topic].stream
        if stream in waiting and last.get(stream, bag_ns) != bag_ns:  # its previous sample is complete
            if scan.profile.wall_clock_ms in scan.meta.get((stream, last[stream]), {}) or groups[stream] >= _PROBE_GROUPS:
                waiting.discard(stream)
        if stream not in waiting:
            return False
        groups[stream] = groups.get(stream, 0) + (last.get(stream) != bag_ns)
        last[stream] = bag_ns
        return True

    _read_into(scan, reader, conns, topics, gen, wanted, lambda: not waiting)


def _read_into(
    scan: Scan, reader: AnyReader, conns: list[Any], topics: dict[str, Topic], gen: Generation,
    wanted: Callable[[Any, int], bool] | None = None, done: Callable[[], bool] | None = None,
) -> None:
    for _, conn, bag_ns, raw in messages(reader, conns, scan.path, gen.WHAT):
        if wanted is not None and not wanted(conn, bag_ns):
            if done is not None and done():
                return
            continue
        k = scan.counts[conn.topic] = scan.counts.get(conn.topic, -1) + 1
        where = f"{conn.topic} message {k}"
        msg = deserialize(reader, raw, conn.msgtype, scan.path, where)
        _take(scan, gen, topics.get(conn.topic), conn.topic, bag_ns, msg, where)


def _take(scan: Scan, gen: Generation, topic: Topic | None, name: str, bag_ns: int, msg: Any, where: str) -> None:
    """File one non-image message into the scan."""
    if name == "/file_version":
        scan.file_version = str(msg.data)
    elif name.startswith("/device_") and name.endswith("/info") and name.count("/") == 2:
        scan.device.update(gen.pairs(msg))
    elif (m := _SENSOR_INFO.match(name)) is not None:
        scan.extra[f"sensor_{m['sensor']}.name"] = gen.pairs(msg).get("Name", "")
    elif (m := _OPTION.match(name)) is not None:
        scan.options[f"sensor_{m['sensor']}.option.{m['name'].replace('_', ' ')}"] = str(msg.data)
    elif topic is None:
        return
    elif topic.leaf in _CAMERA_INFO and hasattr(msg, "width"):
        scan.cams.setdefault(topic.stream, msg)
    elif topic.leaf in ("info", "camera_info"):
        scan.info.setdefault(topic.stream, {}).update(gen.pairs(msg))
    elif topic.leaf in ("image/metadata", "imu/metadata"):
        scan.add_meta(topic.stream, bag_ns, gen.pairs(msg), where)


def _intrinsics(info: dict[str, str], cam: Any | None, width: int, height: int) -> CameraIntrinsics | None:
    """From the CameraInfo message, else from ROS2's ``camera_info`` string; librealsense's model name wins."""
    model = _MODELS.get(info.get("model", ""), info.get("model", "").lower().replace(" ", "_"))
    if cam is not None:
        k = [float(v) for v in (cam.k if hasattr(cam, "k") else cam.K)]
        d = tuple(float(v) for v in (cam.d if hasattr(cam, "d") else cam.D))
        return CameraIntrinsics(width, height, k[0], k[4], k[2], k[5], model or cam.distortion_model or "plumb_bob", d)
    try:
        coeffs = tuple(float(c) for c in info["coeffs"].split(","))
        fx, fy, cx, cy = (float(info[key]) for key in ("fx", "fy", "ppx", "ppy"))
    except (KeyError, ValueError):
        return None
    return CameraIntrinsics(width, height, fx, fy, cx, cy, model or "plumb_bob", coeffs)


def _depth_scale(scan: Scan, stream: str) -> float:
    names = {f".option.{name.replace('_', ' ')}" for name in scan.profile.depth_units}
    for key, value in scan.options.items():
        if key[key.index("."):] in names:
            return float(value)
    first = next((m for (s, _), m in scan.meta.items() if s == stream), {})
    return float(first.get(scan.profile.depth_units_key, scan.profile.default_depth_units))


def _streams(scan: Scan, topics: dict[str, Topic]) -> tuple[StreamSpec, ...]:
    """A spec per image stream; a malformed number in its info (fps, size, depth units) is a located error."""
    specs = []
    for topic in {t.stream: t for t in topics.values() if t.leaf in IMAGE_LEAVES}.values():
        try:
            specs.append(_spec(scan, topic))
        except ValueError as exc:
            raise SourceError(f"malformed stream info: {describe(exc)}", scan.path, f"{topic.prefix} info") from exc
    return tuple(sorted(specs, key=lambda s: (s.kind != "color", s.kind != "depth", s.name)))


def _spec(scan: Scan, topic: Topic) -> StreamSpec:
    """One stream's spec; its topic, source format and clock domain go to ``scan.extra``."""
    info, cam = scan.info.get(topic.stream, {}), scan.cams.get(topic.stream)
    width = int(cam.width) if cam is not None else int(info.get("width", 0))
    height = int(cam.height) if cam is not None else int(info.get("height", 0))
    fps = float(info["fps"]) if info.get("fps") else None
    scale = _depth_scale(scan, topic.stream) if topic.kind == "depth" else None
    spec = StreamSpec(topic.stream, topic.kind, width, height, fps, _ENCODING[topic.kind],
                      _intrinsics(info, cam, width, height), scale)
    first = next((m for (s, _), m in scan.meta.items() if s == topic.stream), {})
    scan.extra.update({f"{topic.stream}.topic": topic.prefix, f"{topic.stream}.format": info.get("encoding", ""),
                       f"{topic.stream}.timestamp_domain": first.get(scan.profile.timestamp_domain, "")})
    return spec


def _counter(meta: dict[str, str], keys: tuple[str, ...], seq: int | None) -> int | None:
    value = next((meta[k] for k in keys if k in meta), None)
    return int(value) if value is not None and value.strip().isdigit() else seq


@dataclass
class _Sample:
    """What the frame pass has met at one bag time: images (decoded), IMU readings and each stream's metadata."""

    bag_ns: int = -1
    images: list[tuple[int, Topic, int, int | None, np.ndarray]] = field(default_factory=list)  # n, topic, header, seq
    imu: list[tuple[str, int, tuple[float, float, float]]] = field(default_factory=list)  # stream, header ns, xyz
    meta: dict[str, dict[str, str]] = field(default_factory=dict)


def _frames(
    path: Path | SourceFile, topics: dict[str, Topic], scan: Scan, gen: Generation, clock: Clock, recording: Recording
) -> Iterator[Frame]:
    """The one pass over every per-sample message: frames in wall-clock order (a small reorder buffer).

    Messages come in bag-time order and every metadata message of a sample carries
    its image's bag time, so a sample is complete when the bag time moves on. The
    IMU readings met on the way are filled into ``recording.imu`` at the end.
    """
    reader = reader_for(path)
    heap: list[tuple[int, int, Frame]] = []
    frames: dict[str, int] = {}
    counts: dict[str, int] = {}
    imu = ImuGather(recording.scratch)  # on disk past a block when the writer gave a scratch folder
    conns = [c for c in reader.connections if c.topic in topics and topics[c.topic].leaf in IMAGE_LEAVES + SAMPLE_LEAVES]
    sample = _Sample()
    for n, conn, bag_ns, raw in messages(reader, conns, scan.path, gen.WHAT):
        if bag_ns != sample.bag_ns:
            yield from _complete(sample, scan, clock, heap, imu)
            sample = _Sample(bag_ns)
        topic = topics[conn.topic]
        if topic.leaf in IMAGE_LEAVES:
            k = frames[topic.stream] = frames.get(topic.stream, -1) + 1
            where = f"{topic.stream} frame {k}"
            try:
                header_ns, seq, image = gen.image(reader, conn, raw, topic.kind, (scan.path, where))
            except DAMAGE as exc:
                raise SourceError(f"cannot decode {topic.stream} image: {describe(exc)}", scan.path, where) from exc
            sample.images.append((n, topic, header_ns, seq, image))
            continue
        k = counts[conn.topic] = counts.get(conn.topic, -1) + 1
        where = f"{conn.topic} message {k}"
        if topic.leaf == "imu/data":
            stamp, xyz = _imu_reading(reader, conn, raw, topic.kind, scan.path, where)
            sample.imu.append((topic.stream, stamp, xyz))
        else:
            sample.meta.setdefault(topic.stream, {}).update(scan.checked(_pairs(reader, conn, raw, gen, scan.path, where), where))
    yield from _complete(sample, scan, clock, heap, imu)
    while heap:
        yield heapq.heappop(heap)[2]
    recording.imu = imu.samples()


def _imu_reading(
    reader: AnyReader, conn: Any, raw: bytes, kind: str, path: Path, where: str
) -> tuple[int, tuple[float, float, float]]:
    """Header stamp (ns) and the accel or gyro vector of one IMU message (struct-parsed when the layout is ROS1's)."""
    if conn.digest == ros1_plain.IMU_MD5:
        stamp, angular, linear = _plain(ros1_plain.imu, raw, conn, path, where)
        return stamp, linear if kind == "accel" else angular
    msg = deserialize(reader, raw, conn.msgtype, path, where)
    vec = msg.linear_acceleration if kind == "accel" else msg.angular_velocity
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec), (vec.x, vec.y, vec.z)


def _pairs(reader: AnyReader, conn: Any, raw: bytes, gen: Generation, path: Path, where: str) -> dict[str, str]:
    """``key -> value`` of one metadata message (struct-parsed when it is a ROS1 KeyValue)."""
    if conn.digest == ros1_plain.KEY_VALUE_MD5:
        key, value = _plain(ros1_plain.key_value, raw, conn, path, where)
        return {key: value}
    return gen.pairs(deserialize(reader, raw, conn.msgtype, path, where))


def _plain(parse: Callable[[bytes], Any], raw: bytes, conn: Any, path: Path, where: str) -> Any:
    """A :mod:`ros1_plain` parser on one message; a damaged one is a located SourceError, as :func:`deserialize` gives."""
    try:
        return parse(raw)
    except ValueError as exc:
        raise SourceError(f"cannot read {conn.msgtype} message ({len(raw)} bytes): {describe(exc)}", path, where) from exc


def _complete(sample: _Sample, scan: Scan, clock: Clock, heap: list[tuple[int, int, Frame]], imu: ImuGather) -> Iterator[Frame]:
    """Put one complete sample's frames on the reorder heap (yielding what leaves it) and its IMU readings aside."""
    for n, topic, header_ns, seq, image in sample.images:
        meta = sample.meta.get(topic.stream, {})
        wall, device = clock(topic.stream, header_ns, sample.bag_ns, meta)
        heapq.heappush(heap, (wall, n, Frame(topic.stream, wall, image, _counter(meta, scan.profile.frame_counter, seq), device)))
        if len(heap) > _REORDER:
            yield heapq.heappop(heap)[2]
    for stream, header_ns, xyz in sample.imu:
        imu.add(stream, clock(stream, header_ns, sample.bag_ns, sample.meta.get(stream, {}))[0], xyz)


def _check_connections(reader: AnyReader, path: Path) -> None:
    """Every connection the file lists has a topic name and a message type (a damaged table can hold NULLs)."""
    for n, conn in enumerate(reader.connections):
        if not isinstance(conn.topic, str) or not isinstance(conn.msgtype, str):
            raise SourceError(f"connection {n} has no topic name or message type (topic {conn.topic!r}, "
                              f"type {conn.msgtype!r})", path, "index")


def _opening(exc: BaseException) -> str:
    """Where opening failed: the index or a message definition (rosbags reads both when it opens a file)."""
    seen: BaseException | None = exc
    while seen is not None:  # rosbags wraps its typesys errors (AnyReaderError from TypesysError)
        if type(seen).__name__ in ("TypesysError", "RuleError", "VisitError"):
            return "message definitions"
        seen = seen.__cause__ or seen.__context__
    return "index"


def open_recording(path: Path | SourceFile, gen: Generation, profile: str | None = None) -> Recording:
    """Open a librealsense recording: the static topics and first metadata now, the one pass over samples lazily."""
    settings = profiles.load(profile or "realsense", RealSenseProfile)
    where = path.path if isinstance(path, SourceFile) else Path(path)
    source = source_file(path) if isinstance(path, SourceFile) or where.is_file() else where
    try:
        reader = reader_for(source)
    except RsdataError:
        raise
    except Exception as exc:  # the library boundary: rosbags opening (index, msgdefs, typesys), sqlite
        raise SourceError(f"cannot read {gen.WHAT}: {describe(exc)}", where, _opening(exc)) from exc
    _check_connections(reader, where)
    topics = topic_map([c.topic for c in reader.connections], settings)
    scan = Scan(where, settings)
    _static(reader, topics, gen, scan)
    _probe(reader, topics, gen, scan)
    streams = _streams(scan, topics)
    if not streams:
        raise SourceError("no RealSense image streams (no /device_N/sensor_N/<Type>_N/image/data topics)", where)
    clock = gen.clock(scan, reader, topics)
    recording = Recording(
        source=where, kind=gen.KIND, episode=sanitize_episode_id(where.name if where.is_dir() else where.stem),
        streams=streams, device=dict(scan.device),
        stream_metadata={"file_version": scan.file_version, **scan.extra, **scan.options},
    )
    recording.frames = lambda: _frames(source, topics, scan, gen, clock, recording)
    return recording
