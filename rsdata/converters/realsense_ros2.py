"""RealSense recordings in the ROS2 rosbag2 sqlite3 (``.db3``) layout of librealsense >= 2.56.

pyrealsense2's ``rs.recorder`` writes a bare ``.db3`` with no ``metadata.yaml``.
A rosbag2 folder (``metadata.yaml`` + ``.db3``) holding the same topics is read
too. The topics are ``/device_0/sensor_N/<Stream>_<i>/...``:

* ``image/data/compressed``: ``sensor_msgs/CompressedImage``, colour PNG, format
  ``"rgb8; png compressed bgr8"``.
* ``image/data/compressedDepth``: ``16UC1; compressedDepth png``, a 12-byte
  compressed_depth header then a 16-bit PNG.
* ``image/data``: a raw ``sensor_msgs/Image`` (the recorder with compression off).
* ``image/metadata``: ``key=value;`` strings.
* ``imu/data``: ``sensor_msgs/Imu``.
* ``info`` and ``camera_info``: strings.
* ``option/<Name>/value``.

The header stamp is only time since recording start. So a frame's wall clock is
its metadata ``system_time`` when non-zero, else its ``timestamp`` when the domain
is ``Global Time``, else the header stamp. ``sensor_timestamp_ns`` is the device
timestamp (metadata ``timestamp``).
"""

from __future__ import annotations

import heapq
import re
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from functools import cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from rsdata.errors import SourceError
from rsdata.format.layout import sanitize_episode_id
from rsdata.format.records import CameraIntrinsics, Frame, ImuSamples, Recording, StreamSpec

KIND = "realsense-ros2"
_MAGIC = b"SQLite format 3\x00"
_PNG = b"\x89PNG\r\n\x1a\n"
_TOPIC = re.compile(r"^/device_0/sensor_(\d+)/([A-Za-z]+)_(\d+)/(.+)$")
_KINDS = {"Color": "color", "Depth": "depth", "Infrared": "infrared", "Fisheye": "infrared"}
_MODELS = {"Brown Conrady": "brown_conrady", "Inverse Brown Conrady": "inverse_brown_conrady",
           "Modified Brown Conrady": "modified_brown_conrady", "None": "none", "Ftheta": "ftheta",
           "Kannala Brandt4": "kannala_brandt4"}
_REORDER = 16  # frames buffered to emit a globally time-sorted sequence


@cache
def _typestore() -> Any:
    return get_typestore(Stores.ROS2_HUMBLE)


def _storage(path: Path) -> Path | None:
    """The ``.db3`` of a bare file or of a rosbag2 folder, else ``None``."""
    if path.is_file():
        return path if path.suffix == ".db3" else None
    if path.is_dir() and (path / "metadata.yaml").is_file():
        return next(iter(sorted(path.glob("*.db3"))), None)
    return None


def detect(path: Path) -> bool:
    """True for a sqlite ``.db3`` (or rosbag2 folder) whose topics include ``/device_0/``.

    A ``.db3`` with the sqlite magic whose tables cannot be read is accepted too, so that
    the damage is reported by :func:`open_recording` rather than as an unknown source.
    """
    db = _storage(path)
    if db is None:
        return False
    try:
        with db.open("rb") as handle:
            if handle.read(16) != _MAGIC:
                return False
    except OSError:
        return False
    try:
        con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
        try:
            row = con.execute("SELECT 1 FROM topics WHERE name LIKE '/device_0/%' LIMIT 1").fetchone()
        finally:
            con.close()
    except sqlite3.Error:
        return True  # a damaged .db3: claim it so open_recording reports the damage
    return row is not None


def _kv(text: str) -> dict[str, str]:
    """Parse librealsense's ``key=value;key=value`` strings."""
    pairs = (item.partition("=") for item in text.split(";") if "=" in item)
    return {k.strip(): v.strip() for k, _, v in pairs}


def _ms_to_ns(value: str | None) -> int | None:
    try:
        return int(Decimal(value) * 1_000_000) if value is not None else None
    except (InvalidOperation, ValueError, OverflowError):  # junk, NaN, inf
        return None


def _times(meta: dict[str, str], header_ns: int) -> tuple[int, int]:
    """(wall-clock ns, device ns) of one sample from its metadata and header stamp."""
    system, device = _ms_to_ns(meta.get("system_time")), _ms_to_ns(meta.get("timestamp"))
    if system:
        wall = system
    elif device is not None and meta.get("timestamp_domain") == "Global Time":
        wall = device
    else:
        wall = header_ns
    return wall, device if device is not None else header_ns


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _messages(path: Path, reader: Reader, conns: list[Any]) -> Iterator[tuple[int, Any, int, Any]]:
    """Deserialised ``(n, connection, bag time, message)``; damage becomes SourceError."""
    it = reader.messages(connections=conns)
    n = 0
    while True:
        try:
            conn, bag_ns, raw = next(it)
            msg = _typestore().deserialize_cdr(raw, conn.msgtype)
        except StopIteration:
            return
        except Exception as exc:  # rosbags/apsw/CDR errors on a damaged file
            raise SourceError(f"cannot read message: {exc}", path, where=f"message {n}") from exc
        yield n, conn, bag_ns, msg
        n += 1


def _open_reader(path: Path) -> Reader:
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise SourceError(f"cannot open rosbag2 recording: {exc}", path) from exc
    return reader


def _stream_names(prefixes: list[tuple[str, str, int]]) -> dict[str, str]:
    """Map ``/device_0/sensor_N/Name_i`` to ``color``/``depth``/``infrared_i``."""
    names: dict[str, str] = {}
    for prefix, ros_name, index in prefixes:
        base = _KINDS[ros_name]
        name = f"{base}_{index}" if base == "infrared" and index else base
        names[prefix] = name if name not in names.values() else f"{name}_{len(names)}"
    return names


def _decode(msg: Any, kind: str) -> np.ndarray:
    """Decode one CompressedImage or Image into the records' array convention."""
    if hasattr(msg, "format"):  # CompressedImage
        fmt, data = msg.format.lower(), bytes(msg.data)
        if "compresseddepth" in fmt:
            data = data[12:] if data[12:20] == _PNG else data
            if data[:8] != _PNG:
                raise ValueError(f"unsupported compressedDepth payload (format {msg.format!r})")
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"undecodable {msg.format!r} image")
        order = "rgb" if re.search(r"compressed\s+rgb", fmt) else "bgr"
    else:  # raw sensor_msgs/Image
        enc, h, w, step = msg.encoding.lower(), int(msg.height), int(msg.width), int(msg.step)
        buf = np.asarray(msg.data, np.uint8)
        chans = {"rgb8": 3, "bgr8": 3, "mono8": 1, "8uc1": 1, "mono16": 2, "16uc1": 2, "z16": 2}.get(enc)
        if chans is None or buf.size < h * step:
            raise ValueError(f"unsupported or short raw image (encoding {msg.encoding!r}, {buf.size} bytes)")
        rows = buf[: h * step].reshape(h, step)
        if chans == 2:
            img = rows[:, : 2 * w].copy().view(">u2" if msg.is_bigendian else "<u2").astype(np.uint16)
        else:
            img = rows[:, : w * chans].reshape(h, w, chans)
            img = img[..., 0] if chans == 1 else img
        order = "bgr" if enc == "bgr8" else "rgb"
    if kind == "depth":
        if img.dtype != np.uint16 or img.ndim != 2:
            raise ValueError(f"depth image is {img.dtype} with shape {img.shape}, expected HxW uint16")
        return img
    if img.dtype != np.uint8:
        raise ValueError(f"{kind} image is {img.dtype}, expected uint8")
    if kind == "infrared":
        return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        img = img[..., :3]
    return np.ascontiguousarray(img[..., ::-1] if order == "bgr" else img)


def _intrinsics(rs_info: dict[str, str], cam: Any | None, w: int, h: int) -> CameraIntrinsics | None:
    """Intrinsics from the CameraInfo message; librealsense's own model name when given."""
    model = _MODELS.get(rs_info.get("model", ""), rs_info.get("model", "").lower().replace(" ", "_"))
    if cam is not None:
        k, d = [float(x) for x in cam.k], tuple(float(x) for x in cam.d)
        model = model or cam.distortion_model or "plumb_bob"
        return CameraIntrinsics(int(cam.width) or w, int(cam.height) or h, k[0], k[4], k[2], k[5], model, d)
    try:
        coeffs = tuple(float(c) for c in rs_info["coeffs"].split(","))
        return CameraIntrinsics(
            w,
            h,
            float(rs_info["fx"]),
            float(rs_info["fy"]),
            float(rs_info["ppx"]),
            float(rs_info["ppy"]),
            model or "plumb_bob",
            coeffs,
        )
    except (KeyError, ValueError):
        return None


def _episode(path: Path) -> str:
    return sanitize_episode_id(path.stem if path.is_file() else path.name)


@dataclass
class _Scan:
    """What the pass over every non-image topic collects."""

    image_topics: set[str] = field(default_factory=set)
    device: dict[str, str] = field(default_factory=dict)
    extra: dict[str, str] = field(default_factory=dict)
    info: dict[str, dict[str, str]] = field(default_factory=dict)  # stream prefix -> info + camera_info
    cams: dict[str, Any] = field(default_factory=dict)  # stream prefix -> first CameraInfo
    meta: dict[tuple[str, int], dict[str, str]] = field(default_factory=dict)  # (prefix, bag ns) -> metadata
    imu: dict[str, list[tuple[int, int, Any]]] = field(default_factory=dict)  # prefix -> (bag ns, stamp, msg)


def _scan(path: Path) -> _Scan:
    scan, reader = _Scan(), _open_reader(path)
    try:
        for c in reader.connections:
            if (m := _TOPIC.match(c.topic)) and m[4].startswith("image/data") and m[2] in _KINDS:
                scan.image_topics.add(c.topic)
        other = [c for c in reader.connections if c.topic not in scan.image_topics]
        for _, conn, bag_ns, msg in _messages(path, reader, other):
            topic, m = conn.topic, _TOPIC.match(conn.topic)
            if topic == "/device_0/info":
                scan.device.update(_kv(msg.data))
            elif topic == "/file_version":
                scan.extra["file_version"] = str(msg.data)
            elif om := re.match(r"^/device_0/sensor_(\d+)/(info|option/(.+)/value)$", topic):
                key = f"sensor_{om[1]}." + (f"option.{om[3].replace('_', ' ')}" if om[3] else "name")
                scan.extra[key] = str(msg.data) if om[3] else _kv(msg.data).get("Name", "")
            elif m:
                prefix, leaf = topic[: -len(m[4]) - 1], m[4]
                if leaf in ("info", "camera_info") and conn.msgtype == "std_msgs/msg/String":
                    scan.info.setdefault(prefix, {}).update(_kv(msg.data))
                elif leaf == "image/camera_info":
                    scan.cams.setdefault(prefix, msg)
                elif leaf in ("image/metadata", "imu/metadata"):
                    scan.meta[(prefix, bag_ns)] = _kv(msg.data)
                elif leaf == "imu/data" and m[2] in ("Accel", "Gyro"):
                    scan.imu.setdefault(prefix, []).append((bag_ns, _stamp(msg), msg))
    finally:
        reader.close()
    return scan


def _specs(scan: _Scan) -> tuple[dict[str, StreamSpec], dict[str, str]]:
    """StreamSpec per stream prefix, and the extra stream metadata they add."""
    found = {(t.split("/image/")[0], m[2], int(m[3])) for t in scan.image_topics if (m := _TOPIC.match(t))}
    names = _stream_names(sorted(found))
    units = next((float(v) for k, v in scan.extra.items() if k.endswith("option.Depth Units")), None)
    specs, extra = {}, {}
    for prefix, ros_name, _ in sorted(found):
        name, kind = names[prefix], _KINDS[ros_name]
        rs_info, cam = scan.info.get(prefix, {}), scan.cams.get(prefix)
        w = int(cam.width) if cam is not None else int(rs_info.get("width", 0))
        h = int(cam.height) if cam is not None else int(rs_info.get("height", 0))
        first = next((v for (p, _), v in scan.meta.items() if p == prefix), {})
        scale = units or (float(first["depth_units"]) if "depth_units" in first else None)
        fps = float(rs_info["fps"]) if rs_info.get("fps") else None
        enc = {"color": "rgb8", "depth": "16UC1", "infrared": "mono8"}[kind]
        specs[prefix] = StreamSpec(name, kind, w, h, fps, enc, _intrinsics(rs_info, cam, w, h),
                                   scale if kind == "depth" else None)
        extra.update({f"{name}.topic": prefix, f"{name}.format": rs_info.get("encoding", ""),
                      f"{name}.timestamp_domain": first.get("timestamp_domain", "")})
    return specs, extra


def _imu(scan: _Scan) -> tuple[ImuSamples, ...]:
    out = []
    for prefix, samples in sorted(scan.imu.items()):
        kind = "accel" if "/Accel_" in prefix else "gyro"
        rows = sorted(((_times(scan.meta.get((prefix, b), {}), s)[0], m) for b, s, m in samples),
                      key=lambda r: r[0])
        vec = [(m.linear_acceleration if kind == "accel" else m.angular_velocity) for _, m in rows]
        xyz = np.array([[v.x, v.y, v.z] for v in vec], np.float64).reshape(-1, 3)
        out.append(ImuSamples(kind, np.array([r[0] for r in rows], np.int64), xyz))
    return tuple(out)


def open_recording(path: Path, profile: str | None = None) -> Recording:
    """Open a RealSense ``.db3``: metadata now, frames lazily. ``profile`` is unused."""
    path = Path(path)
    if _storage(path) is None:
        raise SourceError("not a rosbag2 .db3 file or folder", path)
    scan = _scan(path)
    specs, extra = _specs(scan)

    def frames() -> Iterator[Frame]:
        heap: list[tuple[int, int, Frame]] = []
        counts: dict[str, int] = {}
        rd = _open_reader(path)
        try:
            conns = [c for c in rd.connections if c.topic in scan.image_topics]
            for n, conn, bag_ns, msg in _messages(path, rd, conns):
                prefix = conn.topic.split("/image/")[0]
                spec = specs[prefix]
                k = counts[spec.name] = counts.get(spec.name, -1) + 1
                try:
                    image = _decode(msg, spec.kind)
                except Exception as exc:
                    where = f"{spec.name} frame {k}"
                    raise SourceError(f"cannot decode {spec.name} image: {exc}", path, where=where) from exc
                md = scan.meta.get((prefix, bag_ns), {})
                wall, dev = _times(md, _stamp(msg))
                counter = md.get("Frame Counter", md.get("Frame number"))
                number = int(counter) if counter and counter.isdigit() else None
                heapq.heappush(heap, (wall, n, Frame(spec.name, wall, image, number, dev)))
                if len(heap) > _REORDER:
                    yield heapq.heappop(heap)[2]
        finally:
            rd.close()
        while heap:
            yield heapq.heappop(heap)[2]

    return Recording(source=path, kind=KIND, episode=_episode(path), streams=tuple(specs.values()),
                     frames=frames, imu=_imu(scan), device=scan.device,
                     stream_metadata={**scan.extra, **extra})
