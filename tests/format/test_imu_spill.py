"""IMU samples gathered in one pass are kept on disk past a block, and an ingest writes the same episode either way.

Oracles: hand-made samples for the gatherer; rosbags reading the bag's IMU messages for the
ingested table (values, and stamps up to the one clock offset); and the in-memory path, which
a bag ingested with a tiny block (every sensor spilled many times) must match exactly, MCAP
IMU messages included, leaving no scratch files in the episode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from rsdata.dataset import Dataset
from rsdata.format import imu_spill
from rsdata.format.imu_spill import ImuGather, SpilledImu
from rsdata.format.layout import SCRATCH
from rsdata.format.records import ImuSamples
from rsdata.ingest import ingest
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag


def test_a_sensor_past_one_block_is_kept_on_disk_and_read_back_in_order(tmp_path: Path) -> None:
    gather = ImuGather(tmp_path, block=4, read_block=4)
    for i in range(10):
        gather.add("gyro", 1000 + i, (float(i), 2.0 * i, -1.0))
        assert gather.in_memory() <= 4
    gather.add("accel", 5, (9.8, 0.0, 0.1))
    accel, gyro = gather.samples()
    assert isinstance(accel, ImuSamples) and accel.sensor == "accel" and len(accel) == 1
    assert isinstance(gyro, SpilledImu) and len(gyro) == 10 and gyro.span() == (1000, 1009)
    blocks = list(gyro.blocks())
    assert [len(b[0]) for b in blocks] == [4, 4, 2]
    stamps = np.concatenate([b[0] for b in blocks])
    xyz = np.concatenate([b[1] for b in blocks])
    np.testing.assert_array_equal(stamps, np.arange(1000, 1010))
    np.testing.assert_array_equal(xyz, [[float(i), 2.0 * i, -1.0] for i in range(10)])


def test_samples_out_of_order_are_sorted_whether_kept_in_memory_or_on_disk(tmp_path: Path) -> None:
    stamps = [5, 3, 9, 1, 7, 3]
    for scratch in (None, tmp_path):
        gather = ImuGather(scratch, block=2)
        for t in stamps:
            gather.add("accel", t, (float(t), 0.0, 0.0))
        (accel,) = gather.samples()
        assert isinstance(accel, ImuSamples)  # unordered: read back whole and sorted
        assert accel.timestamp_ns.tolist() == sorted(stamps)
        assert accel.xyz[:, 0].tolist() == [float(t) for t in sorted(stamps)]


def rosbags_imu(bag: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per sensor: header stamps (ns) and the vector ingest keeps (accel: linear acceleration, gyro: angular velocity)."""
    out: dict[str, tuple[list[int], list[tuple[float, float, float]]]] = {}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic.endswith("/imu/data")]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            sensor = "accel" if "/Accel_" in conn.topic else "gyro"
            vec = msg.linear_acceleration if sensor == "accel" else msg.angular_velocity
            stamps, xyz = out.setdefault(sensor, ([], []))
            stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            xyz.append((vec.x, vec.y, vec.z))
    result = {}
    for sensor, (stamps, xyz) in out.items():
        order = np.argsort(stamps, kind="stable")
        result[sensor] = (np.asarray(stamps)[order], np.asarray(xyz)[order])
    return result


def imu_messages(mcap: Path) -> list[tuple[str, int, int, bytes]]:
    with mcap.open("rb") as handle:
        return [(c.topic, m.log_time, m.sequence, m.data) for _s, c, m in make_reader(handle).iter_messages()
                if "imu" in c.topic]


def test_an_ingest_with_the_imu_on_disk_writes_what_the_in_memory_one_writes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = write_realsense_bag(tmp_path / "take.bag", BagSpec(frames=12, width=64, height=48, imu=True))
    ingest([bag], tmp_path / "memory")
    monkeypatch.setattr(imu_spill, "BLOCK", 7)
    spills = []
    real_spill = ImuGather._spill

    def counted(self: ImuGather, sensor: str) -> None:
        spills.append(sensor)
        real_spill(self, sensor)

    monkeypatch.setattr(ImuGather, "_spill", counted)
    ingest([bag], tmp_path / "disk")
    assert spills.count("accel") > 3 and spills.count("gyro") > 3  # both sensors went to disk, block by block
    episodes = {name: Dataset(tmp_path / name).episode("take") for name in ("memory", "disk")}
    folders = {name: tmp_path / name / ep.entry.dir for name, ep in episodes.items()}
    tables = {name: pq.read_table(folder / "imu.parquet") for name, folder in folders.items()}
    assert tables["disk"].num_rows > 50
    oracle = rosbags_imu(bag)  # the third-party reader of the source
    assert set(oracle) == {"accel", "gyro"}
    for sensor, (stamps, xyz) in oracle.items():
        rows = tables["disk"].filter(pc.equal(tables["disk"].column("sensor"), sensor))
        got = np.column_stack([rows.column(c).to_numpy() for c in ("x", "y", "z")])
        np.testing.assert_array_equal(got, xyz)
        wall = rows.column("timestamp_ns").to_numpy()
        assert len(set((wall - stamps).tolist())) == 1  # the device clock put on the epoch by one offset
    assert tables["disk"].equals(tables["memory"])
    assert imu_messages(folders["disk"] / "streams.mcap") == imu_messages(folders["memory"] / "streams.mcap")
    assert not (folders["disk"] / SCRATCH).exists()
    assert SCRATCH not in episodes["disk"].entry.files
    assert episodes["disk"].info["imu_samples"] == episodes["memory"].info["imu_samples"] == tables["disk"].num_rows
