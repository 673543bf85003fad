"""Records that flow from converters to the dataset writer.

Converters produce a :class:`Recording`; the episode writer consumes it. All times
are integer nanoseconds. Images are numpy arrays: colour ``HxWx3 uint8`` in RGB
order, depth ``HxW uint16`` in device units (multiply by ``depth_scale`` for
metres), infrared ``HxW uint8``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

COLOR_CODECS = ("jpeg", "h264", "png")  # how colour frames may be stored (rsdata.format.codecs)

COLOR = "color"
DEPTH = "depth"
# Stamps at or after 2000-01-01 are Unix-epoch times; smaller ones are relative clocks.
EPOCH_2000_NS = 946_684_800 * 10**9


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of one camera stream."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = "plumb_bob"
    coeffs: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class StreamSpec:
    """One image stream of a recording: its geometry, rate and calibration."""

    name: str
    kind: str  # "color" | "depth" | "infrared"
    width: int
    height: int
    fps: float | None = None
    encoding: str = "rgb8"
    intrinsics: CameraIntrinsics | None = None
    depth_scale: float | None = None  # metres per depth unit


@dataclass(frozen=True)
class Frame:
    """One image of one stream, with its real timestamp and device counter."""

    stream: str
    timestamp_ns: int
    image: np.ndarray
    frame_counter: int | None = None
    sensor_timestamp_ns: int | None = None


@dataclass(frozen=True)
class JointTrajectory:
    """Arm joint samples at their own rate; missing quantities are NaN."""

    names: tuple[str, ...]
    timestamp_ns: np.ndarray  # (n,) int64, strictly increasing
    position: np.ndarray  # (n, j) float64
    velocity: np.ndarray  # (n, j) float64
    effort: np.ndarray  # (n, j) float64
    source: str = ""

    def __len__(self) -> int:
        return int(self.timestamp_ns.shape[0])


class ImuSeries(Protocol):
    """Time-ordered samples of one motion sensor, read in blocks (in memory or on disk)."""

    @property
    def sensor(self) -> str:
        """``accel`` or ``gyro`` (RealSense names)."""

    def __len__(self) -> int: ...

    def span(self) -> tuple[int, int]:
        """First and last timestamp (ns); only called when there are samples."""

    def blocks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """``(timestamps (n,) int64, xyz (n, 3) float64)`` in time order, a bounded number of samples at a time."""


@dataclass(frozen=True)
class ImuSamples:
    """Samples of one motion sensor (``accel`` in m/s^2 or ``gyro`` in rad/s), in memory."""

    sensor: str
    timestamp_ns: np.ndarray  # (n,) int64
    xyz: np.ndarray  # (n, 3) float64

    def __len__(self) -> int:
        return int(self.timestamp_ns.shape[0])

    def span(self) -> tuple[int, int]:
        return int(self.timestamp_ns[0]), int(self.timestamp_ns[-1])

    def blocks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        yield self.timestamp_ns, self.xyz


@dataclass(frozen=True)
class SourceLabel:
    """A label the source itself carries (a LeRobot task string), applied at ingest like a labels file.

    ``start``/``end`` are inclusive frame numbers of the primary stream (its ``frame_counter``);
    ``source`` is the file it was read from and ``line`` its 1-based row or line there.
    """

    start: int
    end: int
    type: str
    text: str
    source: str
    line: int = 0


@dataclass
class Recording:
    """What a converter yields for one source: metadata now, frames lazily.

    ``frames`` is a callable returning a fresh iterator in timestamp order so the
    writer can stream a long recording without holding it in memory.
    """

    source: Path
    kind: str
    episode: str
    streams: tuple[StreamSpec, ...] = ()
    frames: Callable[[], Iterator[Frame]] = lambda: iter(())
    joints: JointTrajectory | None = None
    imu: tuple[ImuSeries, ...] = ()  # a converter that reads its source once fills it while frames are iterated
    device: dict[str, str] = field(default_factory=dict)
    annotations_dir: Path | None = None
    labels: tuple[SourceLabel, ...] = ()  # labels read from the source itself (validated like any label)
    stream_metadata: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    # Filled while frames are iterated (e.g. undecodable video frames).
    lost_frames: dict[str, int] = field(default_factory=dict)
    # Set by the writer before it iterates the frames: a folder inside the episode being written where a
    # one-pass converter may keep what it gathers until the frames are done (rsdata.format.imu_spill);
    # the writer removes it. None: keep it in memory.
    scratch: Path | None = None

    def stream(self, name: str) -> StreamSpec | None:
        """Return the stream called ``name`` or ``None``."""
        return next((s for s in self.streams if s.name == name), None)
