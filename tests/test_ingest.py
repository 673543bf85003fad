"""`rsdata ingest`: idempotent, per-source failures, crash-safe commits."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rsdata.dataset import Dataset
from rsdata.dataset.info import dataset_info
from rsdata.errors import DatasetError
from rsdata.format.commit import dataset_lock
from rsdata.ingest import ingest
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag
from rsdata.samples.wam_log import write_wam_json


def mcap_digest(path: Path) -> list[tuple[str, int, int, bytes]]:
    """Every message of an MCAP file by topic, time and sequence (chunk layout may differ)."""
    from mcap.reader import make_reader

    with path.open("rb") as handle:
        return [(c.topic, m.log_time, m.sequence, m.data) for _s, c, m in make_reader(handle).iter_messages()]


def small_bag(path: Path, frames: int = 8, seed: int = 0) -> Path:
    return write_realsense_bag(path, BagSpec(frames=frames, width=64, height=48, seed=seed))


def test_unchanged_sources_are_skipped_and_changed_ones_reingested(tmp_path: Path) -> None:
    bag = small_bag(tmp_path / "a.bag")
    out = tmp_path / "ds"
    assert [r.status for r in ingest([bag], out).results] == ["ingested"]
    assert [r.status for r in ingest([bag], out).results] == ["skipped"]
    os.utime(bag, ns=(time.time_ns(), time.time_ns()))  # touched, same content: still skipped
    assert [r.status for r in ingest([bag], out).results] == ["skipped"]
    small_bag(bag, frames=5, seed=3)
    assert [r.status for r in ingest([bag], out).results] == ["ingested"]
    ds = Dataset(out)
    entry = ds.manifest.get("a")
    assert entry is not None and entry.revision == 2
    assert sorted(p.name for p in (out / "episodes").iterdir()) == ["a.r2"]
    assert len(ds.episode("a").stream_frames("color")) == 5


def test_a_failing_source_is_reported_and_the_others_still_land(tmp_path: Path) -> None:
    good = small_bag(tmp_path / "good.bag")
    bad = tmp_path / "bad.json"
    bad.write_text('[{"time": 2.0, "position": [0,0,0]}, {"time": 1.0, "position": [0,0,0]}]')
    missing = tmp_path / "nothing.bag"
    report = ingest([bad, good, missing], tmp_path / "ds")
    status = {Path(r.source).name: r for r in report.results}
    assert status["good.bag"].status == "ingested"
    assert status["bad.json"].status == "failed" and "sample 1" in status["bad.json"].message
    assert status["nothing.bag"].status == "failed"
    assert Dataset(tmp_path / "ds").episode_ids == ["good"]


def test_commits_do_not_read_the_manifest_again_however_many_sources(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each commit lists its episode in the manifest it holds under the lock: reads stay O(1) in the source count."""
    import rsdata.format.manifest as manifest_module

    reads = 0
    real = manifest_module._load_json

    def counted(path: Path) -> object:
        nonlocal reads
        reads += 1
        return real(path)

    monkeypatch.setattr(manifest_module, "_load_json", counted)
    counts = []
    for n in (2, 5):
        reads = 0
        bags = [small_bag(tmp_path / f"src{n}" / f"b{k}.bag", frames=3, seed=k) for k in range(n)]
        report = ingest(bags, tmp_path / f"ds{n}")
        assert [r.status for r in report.results] == ["ingested"] * n
        counts.append(reads)
    assert counts[0] == counts[1]
    assert Dataset(tmp_path / "ds5").episode_ids == [f"b{k}" for k in range(5)]


def test_parallel_workers_give_the_same_episodes(tmp_path: Path) -> None:
    bags = [small_bag(tmp_path / f"b{i}.bag", seed=i) for i in range(3)]
    serial = ingest(bags, tmp_path / "s", workers=1)
    parallel = ingest(bags, tmp_path / "p", workers=2)
    assert not serial.failed and not parallel.failed
    a, b = Dataset(tmp_path / "s"), Dataset(tmp_path / "p")
    assert sorted(a.episode_ids) == sorted(b.episode_ids)
    for ep in a.episode_ids:
        assert a.episode(ep).entry.files["frames.parquet"].sha256 == b.episode(ep).entry.files["frames.parquet"].sha256


def test_same_names_from_different_folders_get_distinct_episodes(tmp_path: Path) -> None:
    one = small_bag(tmp_path / "x" / "take.bag")
    two = small_bag(tmp_path / "y" / "take.bag", seed=1)
    ingest([one, two], tmp_path / "ds")
    assert Dataset(tmp_path / "ds").episode_ids == ["x_take", "y_take"]  # each named with its folder
    assert [r.status for r in ingest([two, one], tmp_path / "ds").results] == ["skipped", "skipped"]
    three = small_bag(tmp_path / "z" / "x_take.bag", seed=2)  # an id already taken: a suffix
    four = small_bag(tmp_path / "w" / "x" / "take.bag", seed=3)  # no name clash within this run: its own name
    ingest([three, four], tmp_path / "ds")
    assert Dataset(tmp_path / "ds").episode_ids == ["x_take", "y_take", "x_take-2", "take"]


def test_a_second_writer_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Past the lock timeout (here 0.2 s; tests/robustness/test_concurrent_writers.py has the waiting)."""
    monkeypatch.setenv("RSDATA_LOCK_TIMEOUT", "0.2")
    bag = small_bag(tmp_path / "a.bag")
    ingest([bag], tmp_path / "ds")
    with dataset_lock(tmp_path / "ds"), pytest.raises(DatasetError, match="another rsdata process"):
        ingest([bag], tmp_path / "ds", force=True)


def test_a_non_dataset_folder_is_not_overwritten(tmp_path: Path) -> None:
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match="not an rsdata dataset"):
        ingest([small_bag(tmp_path / "a.bag")], tmp_path / "ds")
    assert (tmp_path / "ds" / "notes.txt").read_text() == "mine"


def wait_for_episode_being_written(dataset: Path, proc: subprocess.Popen[bytes], timeout: float = 60.0) -> bool:
    """Block until an episode's temporary folder exists (True) or the process ends (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        root = dataset / "episodes"
        if root.is_dir() and any(p.name.startswith(".tmp-") for p in root.iterdir()):
            return True
        time.sleep(0.01)
    return False


@pytest.mark.slow
def test_killing_ingest_at_any_moment_leaves_a_readable_dataset(tmp_path: Path) -> None:
    bags = [write_realsense_bag(tmp_path / f"k{i}.bag", BagSpec(frames=25, width=320, height=240, seed=i)) for i in range(4)]
    bags.append(write_wam_json(tmp_path / "arm.json", n=400))
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "rsdata", "ingest", *map(str, bags), "--out", str(out)]
    partial_states = 0
    rng = random.Random(0)
    for _trial in range(6):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        writing = wait_for_episode_being_written(out, proc)
        time.sleep(rng.uniform(0.0, 0.2))  # somewhere inside writing or committing an episode
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        partial_states += writing
        info = dataset_info(out)  # reads without error
        assert info["episodes"] <= 5
        assert Dataset(out).verify() == []
        if info["episodes"] == 5:
            break
    assert partial_states > 0, "no kill landed while an episode was being written"
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    info = dataset_info(out)
    assert info["episodes"] == 5 and info["incomplete"] == []
    clean = ingest(bags, tmp_path / "clean")
    assert not clean.failed
    a, b = Dataset(out), Dataset(tmp_path / "clean")
    assert sorted(a.episode_ids) == sorted(b.episode_ids)
    for ep in a.episode_ids:
        assert mcap_digest(a.episode(ep).mcap_path) == mcap_digest(b.episode(ep).mcap_path)
        assert a.episode(ep).entry.files["frames.parquet"] == b.episode(ep).entry.files["frames.parquet"]


def test_a_wam_log_attaches_to_its_episode_and_aligns_by_time(tmp_path: Path) -> None:
    from rsdata.converters.joint_attach import attach_joints
    from rsdata.samples.realsense_bag import START_WALL_MS

    bag = small_bag(tmp_path / "take.bag", frames=30)
    log = write_wam_json(tmp_path / "take_arm.json", n=250, rate_hz=250.0, start_s=START_WALL_MS / 1000)
    ingest([bag], tmp_path / "ds")
    message = attach_joints(tmp_path / "ds", "take", log)
    assert "250 joint samples" in message
    ds = Dataset(tmp_path / "ds")
    assert ds.manifest.get("take").revision == 2
    assert ds.verify() == []
    ep = ds.episode("take")
    assert ep.info["joint_samples"] == 250
    topics = {c for c, _t, _s, _d in mcap_digest(ep.mcap_path)}
    assert {"/joints", "/color/image", "/depth/image"} <= topics
    at_frames = ep.joints_at("color")
    assert at_frames.shape == (30, 7)
    assert not np.isnan(at_frames).any()  # the 1 s log covers the 1 s of frames
    joints = ep.joints()
    assert np.allclose(at_frames[0], joints.position[0], atol=0.05)
    assert len(ep.color(0, 30)) == 30


def test_attaching_a_relative_clock_log_shifts_it_and_says_so(tmp_path: Path) -> None:
    from rsdata.converters.joint_attach import attach_joints
    from rsdata.samples.wam_log import write_barrett_csv

    ingest([small_bag(tmp_path / "take.bag", frames=10)], tmp_path / "ds")
    csv = write_barrett_csv(tmp_path / "run.csv", n=200, joints=4)
    assert "shifted" in attach_joints(tmp_path / "ds", "take", csv)
    ep = Dataset(tmp_path / "ds").episode("take")
    assert ep.joints().timestamp_ns[0] == ep.stream_frames("depth")["timestamp_ns"].iloc[0]
    assert any("relative clock" in w for w in ep.info["warnings"])


def test_a_damaged_file_in_a_folder_does_not_stop_the_others(tmp_path: Path) -> None:
    folder = tmp_path / "takes"
    good = small_bag(folder / "good.bag")
    bad = small_bag(folder / "flipped.bag", seed=1)
    data = bytearray(bad.read_bytes())
    for i in range(200, len(data), 997):
        data[i] ^= 0xFF
    bad.write_bytes(bytes(data))
    report = ingest([folder], tmp_path / "ds")
    status = {Path(r.source).name: r for r in report.results}
    assert status[good.name].status == "ingested"
    assert status["flipped.bag"].status == "failed"
    assert "flipped.bag" in status["flipped.bag"].message


def test_the_same_source_named_twice_is_one_episode(tmp_path: Path) -> None:
    bag = small_bag(tmp_path / "take.bag")
    report = ingest([bag, bag, tmp_path], tmp_path / "ds")
    assert [r.status for r in report.results] == ["ingested"]
    assert Dataset(tmp_path / "ds").episode_ids == ["take"]


def test_a_reingested_episode_keeps_its_attached_log(tmp_path: Path) -> None:
    from rsdata.converters.joint_attach import attach_joints
    from rsdata.samples.realsense_bag import START_WALL_MS

    bag = small_bag(tmp_path / "take.bag", frames=30)
    log = write_wam_json(tmp_path / "arm.json", n=100, start_s=START_WALL_MS / 1000)
    ingest([bag], tmp_path / "ds")
    attach_joints(tmp_path / "ds", "take", log)
    assert [r.status for r in ingest([bag], tmp_path / "ds").results] == ["skipped"]
    small_bag(bag, frames=20, seed=5)
    report = ingest([bag], tmp_path / "ds")
    assert report.results[0].status == "ingested"
    assert any(w.startswith("re-attached 100 joint samples") for w in report.results[0].warnings)
    assert Dataset(tmp_path / "ds").episode("take").info["joint_samples"] == 100


def test_a_log_from_another_time_is_refused(tmp_path: Path) -> None:
    from rsdata.converters.joint_attach import attach_joints
    from rsdata.errors import SourceError

    ingest([small_bag(tmp_path / "take.bag")], tmp_path / "ds")
    log = write_wam_json(tmp_path / "other_day.json", n=50, start_s=1_600_000_000.0)
    with pytest.raises(SourceError, match="no overlap"):
        attach_joints(tmp_path / "ds", "take", log)
    assert Dataset(tmp_path / "ds").manifest.get("take").revision == 1
