"""IMU samples a one-pass converter gathers while it reads frames, kept on disk past one block.

A RealSense recording's IMU readings (200 Hz accel and 400 Hz gyro) come
interleaved with its frames and are written after them. Held in memory, they grew
with the recording: 32 bytes a sample, ~69 MB an hour, doubled by the sort and the
table. With a scratch folder (the writer gives one inside the episode being
written), each sensor's samples go to two raw files there, a block at a time, and
the writer reads them back a block at a time (:class:`SpilledImu`). Without one,
they stay in memory as before (:class:`~rsdata.format.records.ImuSamples`).

Samples are written in time order. A sensor whose samples came out of order is
read back whole and sorted, so that rare case alone is held in memory.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rsdata.format.records import ImuSamples, ImuSeries

BLOCK = 1 << 12  # samples of a sensor kept in memory before they go to disk (128 kB)
READ_BLOCK = 1 << 14  # samples read back at a time (512 kB)


@dataclass(frozen=True)
class SpilledImu:
    """One sensor's samples in two raw files: int64 timestamps and float64 xyz triples."""

    sensor: str
    stamps_path: Path
    xyz_path: Path
    count: int
    first_ns: int
    last_ns: int
    block: int = READ_BLOCK

    def __len__(self) -> int:
        return self.count

    def span(self) -> tuple[int, int]:
        return self.first_ns, self.last_ns

    def blocks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        for start in range(0, self.count, self.block):
            n = min(self.block, self.count - start)
            stamps = np.fromfile(self.stamps_path, np.int64, n, offset=start * 8)
            xyz = np.fromfile(self.xyz_path, np.float64, 3 * n, offset=start * 24)
            if len(stamps) != n or len(xyz) != 3 * n:
                raise OSError(f"{self.stamps_path.parent}: IMU scratch files of {self.sensor} are cut short")
            yield stamps, xyz.reshape(n, 3)


class ImuGather:
    """The samples of each sensor as they come; at most ``block`` a sensor in memory when there is a scratch folder."""

    def __init__(self, scratch: Path | None = None, block: int | None = None, read_block: int | None = None) -> None:
        self._scratch, self._block, self._read_block = scratch, block or BLOCK, read_block or READ_BLOCK
        self._stamps: dict[str, array[int]] = {}
        self._xyz: dict[str, array[float]] = {}
        self._spilled: dict[str, int] = {}  # samples of a sensor on disk
        self._first: dict[str, int] = {}
        self._last: dict[str, int] = {}
        self._ordered: dict[str, bool] = {}
        self._number: dict[str, int] = {}  # sensor names come from the source: files are named by number

    def add(self, sensor: str, wall_ns: int, xyz: tuple[float, float, float]) -> None:
        stamps = self._stamps.get(sensor)
        if stamps is None:
            stamps = self._stamps[sensor] = array("q")
            self._xyz[sensor] = array("d")
            self._first[sensor], self._last[sensor], self._ordered[sensor] = wall_ns, wall_ns, True
            self._number[sensor] = len(self._number)
        elif wall_ns < self._last[sensor]:
            self._ordered[sensor] = False
        self._last[sensor] = max(self._last[sensor], wall_ns)  # an ordered sensor's first stamp is its first sample's
        stamps.append(wall_ns)
        self._xyz[sensor].extend(xyz)
        if self._scratch is not None and len(stamps) >= self._block:
            self._spill(sensor)

    def in_memory(self) -> int:
        """Samples held in memory now, all sensors."""
        return sum(len(s) for s in self._stamps.values())

    def samples(self) -> tuple[ImuSeries, ...]:
        """Every sensor's samples in time order (sensors by name)."""
        out: list[ImuSeries] = []
        for sensor in sorted(self._stamps):
            if sensor not in self._spilled:
                out.append(_sorted(sensor, np.frombuffer(self._stamps[sensor], np.int64),
                                   np.frombuffer(self._xyz[sensor], np.float64).reshape(-1, 3)))
                continue
            self._spill(sensor)
            stamps_path, xyz_path = self._paths(sensor)
            spilled = SpilledImu(sensor, stamps_path, xyz_path, self._spilled[sensor], self._first[sensor],
                                 self._last[sensor], self._read_block)
            if self._ordered[sensor]:
                out.append(spilled)
            else:  # out of order: read back whole and sorted (the one case held in memory)
                parts = list(spilled.blocks())
                out.append(_sorted(sensor, np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])))
        return tuple(out)

    def _paths(self, sensor: str) -> tuple[Path, Path]:
        assert self._scratch is not None
        number = self._number[sensor]
        return self._scratch / f"imu{number}.stamps", self._scratch / f"imu{number}.xyz"

    def _spill(self, sensor: str) -> None:
        stamps_path, xyz_path = self._paths(sensor)
        with stamps_path.open("ab") as stamps, xyz_path.open("ab") as xyz:
            self._stamps[sensor].tofile(stamps)
            self._xyz[sensor].tofile(xyz)
        self._spilled[sensor] = self._spilled.get(sensor, 0) + len(self._stamps[sensor])
        self._stamps[sensor], self._xyz[sensor] = array("q"), array("d")


def _sorted(sensor: str, stamps: np.ndarray, xyz: np.ndarray) -> ImuSamples:
    order = np.argsort(stamps, kind="stable")
    return ImuSamples(sensor, stamps[order], xyz[order])
