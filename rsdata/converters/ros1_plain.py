"""Two ROS1 messages of fixed layout read with ``struct``: ``sensor_msgs/Imu`` and ``diagnostic_msgs/KeyValue``.

A librealsense bag holds about 20 IMU samples and 10 metadata key-value
messages for every frame. rosbags' generated deserialisers build nested message
objects for each, ~23 µs a message: 0.2 s of a 300-frame bag's 0.65 s frame pass
(docs/benchmarks.md). These parsers return only the fields ingest reads. They
are used only for connections whose ROS1 md5sum is the standard definition's, so
the layout is known, and they check what rosbags checks: every length against the
bytes left, strict UTF-8, and no bytes left over.
"""

from __future__ import annotations

import struct

IMU_MD5 = "6a62c6daae103f4ff57a132d6f95cec2"  # sensor_msgs/Imu
KEY_VALUE_MD5 = "cf57fdc6617a881a88c16e768132149c"  # diagnostic_msgs/KeyValue

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<4xiI")  # header: seq (skipped), stamp sec (signed, as rosbags reads it), nsec
_VEC3 = struct.Struct("<3d")
_IMU_BODY = (4 + 9 + 3 + 9 + 3 + 9) * 8  # orientation, its covariance, angular velocity, ..., linear acceleration, ...
_ANGULAR, _LINEAR = (4 + 9) * 8, (4 + 9 + 3 + 9) * 8  # offsets inside the body


def _string(raw: bytes | memoryview, off: int, what: str) -> tuple[str, int]:
    """The ROS1 string at ``off`` (uint32 length, UTF-8 bytes) and the offset after it."""
    if off + 4 > len(raw):
        raise ValueError(f"{len(raw)}-byte message ends inside the {what} length at byte {off}")
    (size,) = _U32.unpack_from(raw, off)
    if off + 4 + size > len(raw):
        raise ValueError(f"{what} of {size} bytes at byte {off + 4} runs past the end of the {len(raw)}-byte message")
    return bytes(raw[off + 4 : off + 4 + size]).decode(), off + 4 + size


def imu(raw: bytes | memoryview) -> tuple[int, tuple[float, float, float], tuple[float, float, float]]:
    """Header stamp (ns), angular velocity and linear acceleration of one ROS1 ``sensor_msgs/Imu``."""
    if len(raw) < 16:
        raise ValueError(f"Imu message of {len(raw)} bytes is shorter than its 16-byte header")
    sec, nsec = _STAMP.unpack_from(raw, 0)
    _frame_id, off = _string(raw, 12, "frame_id")
    if len(raw) != off + _IMU_BODY:
        raise ValueError(f"Imu message of {len(raw)} bytes: expected {off + _IMU_BODY} for a {off - 16}-byte frame_id")
    angular: tuple[float, float, float] = _VEC3.unpack_from(raw, off + _ANGULAR)
    linear: tuple[float, float, float] = _VEC3.unpack_from(raw, off + _LINEAR)
    return sec * 10**9 + nsec, angular, linear


def key_value(raw: bytes | memoryview) -> tuple[str, str]:
    """Key and value of one ROS1 ``diagnostic_msgs/KeyValue``."""
    key, off = _string(raw, 0, "key")
    value, off = _string(raw, off, "value")
    if off != len(raw):
        raise ValueError(f"KeyValue message of {len(raw)} bytes has {len(raw) - off} bytes after its value")
    return key, value


PARSERS = {IMU_MD5: imu, KEY_VALUE_MD5: key_value}  # md5sum -> parser, for readers that pick by connection
