"""Frame sources for ``rsdata stream``: each yields ``(frame number, timestamp_ns, RGB uint8 array)``.

* a video file (PyAV), timestamps from the container's presentation times;
* an OpenCV camera index (``"0"``), read by a thread of its own: when the model falls
  behind, only the newest frame is kept and the others are counted in ``dropped``;
* an rsdata episode (``DATASET::EPISODE``), its colour stream with recorded timestamps;
* a RealSense ``.bag`` (any source :func:`rsdata.converters.registry.open_recording` opens),
  optionally paced at the recorded rate (``realtime``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

Item = tuple[int, int, np.ndarray]


class FrameSource:
    """Iterable of frames; ``dropped`` counts frames lost before the consumer saw them."""

    name = "source"
    dropped = 0

    def __iter__(self) -> Iterator[Item]:
        raise NotImplementedError


class VideoSource(FrameSource):
    """Every frame of a video file, decoded with PyAV."""

    def __init__(self, path: Path) -> None:
        self.path, self.name = Path(path), Path(path).name

    def __iter__(self) -> Iterator[Item]:
        import av

        with av.open(str(self.path)) as container:
            stream = container.streams.video[0]
            base = stream.time_base
            for n, frame in enumerate(container.decode(stream)):
                ns = int(frame.pts * base * 1_000_000_000) if frame.pts is not None and base else n * 33_333_333
                yield n, ns, frame.to_ndarray(format="rgb24")


class EpisodeSource(FrameSource):
    """The colour frames of one rsdata episode, in frame order, at their recorded timestamps."""

    def __init__(self, dataset: Path, episode: str) -> None:
        from rsdata.dataset import Dataset

        self.episode = Dataset(dataset).episode(episode)
        self.name = f"{Path(dataset).name}::{episode}"

    def __iter__(self) -> Iterator[Item]:
        rows = self.episode.stream_frames("color")
        indices = [int(i) for i in rows.index]
        for i, rgb in self.episode.iter_color(indices):
            yield i, int(rows.at[i, "timestamp_ns"]), rgb


class RecordingSource(FrameSource):
    """Colour frames of a recording a converter opens (RealSense ``.bag``), optionally in real time."""

    def __init__(self, path: Path, realtime: bool = False, stream: str = "color") -> None:
        self.path, self.name, self.realtime, self.stream = Path(path), Path(path).name, realtime, stream

    def __iter__(self) -> Iterator[Item]:
        from rsdata.converters.registry import open_recording

        recording = open_recording(self.path)
        start: tuple[float, int] | None = None
        n = 0
        for frame in recording.frames():
            if frame.stream != self.stream:
                continue
            if self.realtime:
                start = start or (time.monotonic(), frame.timestamp_ns)
                wait = (frame.timestamp_ns - start[1]) / 1e9 - (time.monotonic() - start[0])
                if wait > 0:
                    time.sleep(wait)
            yield n, frame.timestamp_ns, np.ascontiguousarray(frame.image)
            n += 1


class CameraSource(FrameSource):
    """A live OpenCV camera; a reader thread keeps only the newest frame, counting the ones it replaced."""

    def __init__(self, index: int, max_frames: int | None = None) -> None:
        self.index, self.name, self.max_frames = index, f"camera {index}", max_frames
        self.dropped = 0
        self._slot: Item | None = None
        self._done = False
        self._cond = threading.Condition()

    def _read(self, capture: object) -> None:
        import cv2

        n = 0
        while not self._done and (self.max_frames is None or n < self.max_frames):
            ok, bgr = capture.read()  # type: ignore[attr-defined]
            if not ok:
                break
            item = (n, time.time_ns(), cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            with self._cond:
                if self._slot is not None:
                    self.dropped += 1  # the model is behind: never queue, never block
                self._slot = item
                self._cond.notify()
            n += 1
        with self._cond:
            self._done = True
            self._cond.notify()

    def __iter__(self) -> Iterator[Item]:
        import cv2

        capture = cv2.VideoCapture(self.index)
        if not capture.isOpened():
            raise OSError(f"cannot open camera {self.index}")
        reader = threading.Thread(target=self._read, args=(capture,), daemon=True)
        reader.start()
        try:
            while True:
                with self._cond:
                    while self._slot is None and not self._done:
                        self._cond.wait()
                    item, self._slot = self._slot, None
                if item is None:
                    return
                yield item
        finally:
            self._done = True
            reader.join(timeout=2)
            capture.release()


def open_source(spec: str, episode: str | None = None, realtime: bool = False) -> FrameSource:
    """``"0"`` → camera, ``DATASET::EPISODE`` or a dataset folder with ``episode`` → episode, ``.bag`` → recording,
    anything else → video file."""
    if spec.isdigit():
        return CameraSource(int(spec))
    if "::" in spec:
        dataset, _, name = spec.rpartition("::")
        return EpisodeSource(Path(dataset), name)
    path = Path(spec)
    if episode is not None or path.is_dir():
        if episode is None:
            raise ValueError(f"{spec} is a folder: give --episode or DATASET::EPISODE")
        return EpisodeSource(path, episode)
    if path.suffix.lower() == ".bag":
        return RecordingSource(path, realtime)
    if not path.is_file():
        raise FileNotFoundError(f"no such video: {spec}")
    return VideoSource(path)
