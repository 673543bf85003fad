"""Tests of the Barrett WAM joint-log converter (JSON dumps, libbarrett CSVs, ROS1 bags)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rsdata.converters import wam_log
from rsdata.errors import ProfileError, SourceError
from rsdata.samples.wam_log import START_S, write_barrett_csv, write_wam_json

FIXTURES = Path(__file__).resolve().parents[2].parent / "shared" / "fixtures"
real = pytest.mark.skipif(
    not FIXTURES.is_dir(), reason="../shared/fixtures is absent: real-fixture test skipped"
)

REAL_JSON = FIXTURES / "amir-noohian+dynamics-estimation/pest_2dof_nogravity/wam_data/state_4.json"
REAL_CSV = FIXTURES / "fahaghverd+wam_hybrid_control/Libbarrett_Computed_Torque_Controller/build/bin/data.csv"
REAL_BAG = (
    FIXTURES / "OSUrobotics+barrett_wam_grasp_capture_host/grasp_manager/data/CD_middle/1/cd_middel_1_1.bag"
)
REALSENSE_BAG = FIXTURES / "IntelRealSense+librealsense/unit-tests/resources/single_depth_color_640x480.bag"


def _rate(rec) -> float:
    return 1e9 / float(np.median(np.diff(rec.joints.timestamp_ns)))


def _edit_csv_time(path: Path, line: int, value: str) -> None:
    """Replace the time field of 1-based ``line``."""
    lines = path.read_text().splitlines()
    fields = lines[line - 1].split(",")
    lines[line - 1] = ",".join([value, *fields[1:]])
    path.write_text("\n".join(lines) + "\n")


# --- real fixtures -----------------------------------------------------------------------------


@real
def test_real_json_dump() -> None:
    rec = wam_log.open_recording(REAL_JSON, profile="wam7_json")
    raw = json.loads(REAL_JSON.read_text())
    j = rec.joints
    assert rec.kind == "wam_log" and rec.episode == "state_4" and rec.streams == ()
    assert len(j) == 2501 and j.names == ("j1", "j2", "j3", "j4", "j5", "j6", "j7")
    assert j.position.shape == j.velocity.shape == j.effort.shape == (2501, 7)
    assert j.timestamp_ns.dtype == np.int64
    assert j.timestamp_ns[0] == 1749429321868410800  # "time": 1749429321.8684108
    assert j.position[0].tolist() == raw[0]["position"]
    assert j.velocity[0].tolist() == raw[0]["velocity"]
    assert j.effort[-1].tolist() == raw[-1]["effort"]
    assert _rate(rec) == pytest.approx(250.0, rel=0.01)
    assert np.all(np.diff(j.timestamp_ns) > 0)


@real
def test_real_json_without_profile_uses_generic_names() -> None:
    rec = wam_log.open_recording(REAL_JSON)
    assert rec.joints.names == tuple(f"joint_{i}" for i in range(1, 8))


@real
def test_real_csv_two_runs_is_an_error_naming_the_line() -> None:
    # Lines 1-1402: run 1 (no header); line 1403: header; line 1404: run 2 restarts at 8e-06 s.
    with pytest.raises(SourceError) as info:
        wam_log.open_recording(REAL_CSV, profile="barrett_logger_wam4")
    err = info.value
    assert err.where == "line 1404"
    assert "line 1403" in err.message and "restarts" in err.message and "split" in err.message
    assert "2.555 s" in err.message and "8e-06 s" in err.message


@real
def test_real_csv_first_run_alone(tmp_path: Path) -> None:
    part = tmp_path / "run1.csv"
    part.write_text("".join(REAL_CSV.read_text().splitlines(keepends=True)[:1402]))
    rec = wam_log.open_recording(part)  # the shipped 29-column profile is picked by column count
    j = rec.joints
    assert rec.device["profile"] == "barrett_logger_wam4"
    assert len(j) == 1402 and j.names == ("j1", "j2", "j3", "j4")
    assert _rate(rec) == pytest.approx(500.0, rel=1e-3)
    assert j.timestamp_ns[0] == 8_000 and j.timestamp_ns[-1] == 2_555_000_000
    assert j.position[0].tolist() == [0.4983611393, 0.4997519356, 0.9991332151, 0.9997293679]
    assert j.effort[0, 0] == -30.0  # first torque group (saturated controller command)


@real
def test_real_csv_second_run_with_header(tmp_path: Path) -> None:
    part = tmp_path / "run2.csv"
    part.write_text("".join(REAL_CSV.read_text().splitlines(keepends=True)[1402:]))
    rec = wam_log.open_recording(part, profile="barrett_logger_wam4")
    assert len(rec.joints) == 1001


@real
def test_real_bag_joint_states() -> None:
    rec = wam_log.open_recording(REAL_BAG)
    j = rec.joints
    assert len(j) == 86
    assert j.names == ("inner_f1", "inner_f2", "inner_f3", "spread", "outer_f1", "outer_f2", "outer_f3")
    assert j.timestamp_ns[0] == 1471638441_948665030  # header.stamp, not bag time
    assert np.all(np.isnan(j.velocity)) and np.all(np.isnan(j.effort))  # effort has 4 values: dropped
    assert any("effort" in w for w in rec.warnings)
    assert rec.episode == "cd_middel_1_1"


@real
def test_detect_real_files() -> None:
    assert wam_log.detect(REAL_JSON)
    assert wam_log.detect(REAL_CSV)
    assert wam_log.detect(REAL_BAG)
    assert not wam_log.detect(REALSENSE_BAG)


# --- generated files ---------------------------------------------------------------------------


def test_generated_json_round_trip(tmp_path: Path) -> None:
    path = write_wam_json(tmp_path / "Run 01.json", n=300)
    raw = json.loads(path.read_text())
    rec = wam_log.open_recording(path, profile="wam7_json")
    j = rec.joints
    assert rec.episode == "run_01" and len(j) == 300
    assert j.timestamp_ns[0] == int(START_S) * 10**9
    assert np.array_equal(j.position, np.array([s["position"] for s in raw]))
    assert np.array_equal(j.effort, np.array([s["effort"] for s in raw]))
    assert _rate(rec) == pytest.approx(250.0, rel=0.05)
    assert wam_log.detect(path)


@pytest.mark.parametrize(("joints", "header", "profile"), [(4, False, "barrett_logger_wam4"),
                                                            (7, True, "barrett_logger_wam7")])
def test_generated_csv_round_trip(tmp_path: Path, joints: int, header: bool, profile: str) -> None:
    path = write_barrett_csv(tmp_path / "log.csv", n=400, joints=joints, header=header)
    rec = wam_log.open_recording(path)
    assert rec.device["profile"] == profile
    table = np.loadtxt(path, delimiter=",", skiprows=int(header))
    j = rec.joints
    assert len(j) == 400 and len(j.names) == joints
    assert np.array_equal(j.timestamp_ns, np.round(table[:, 0] * 1e9).astype(np.int64))
    pos_col = 1 + 3 * joints if joints == 4 else 1  # after ref position, velocity, acceleration
    assert np.array_equal(j.position, table[:, pos_col:pos_col + joints])
    assert _rate(rec) == pytest.approx(500.0)
    assert wam_log.detect(path)


def test_user_profile_path(tmp_path: Path) -> None:
    path = write_barrett_csv(tmp_path / "log.csv", n=50, joints=7)
    prof = tmp_path / "mine.toml"
    prof.write_text('kind = "wam_log"\nformat = "csv"\njoints = ["a","b","c","d","e","f","g"]\n'
                    'layout = ["time", "q", "dq", "tau"]\nposition = "q"\nvelocity = ""\neffort = "tau"\n')
    j = wam_log.open_recording(path, profile=str(prof)).joints
    assert j.names == tuple("abcdefg") and np.all(np.isnan(j.velocity))


def test_json_time_goes_back_names_sample(tmp_path: Path) -> None:
    path = write_wam_json(tmp_path / "w.json", n=50)
    raw = json.loads(path.read_text())
    raw[17]["time"] = raw[10]["time"]
    path.write_text(json.dumps(raw))
    with pytest.raises(SourceError, match="goes back") as info:
        wam_log.open_recording(path)
    assert info.value.where == "sample 17"


def test_json_duplicate_and_nan_time(tmp_path: Path) -> None:
    path = write_wam_json(tmp_path / "w.json", n=20)
    raw = json.loads(path.read_text())
    raw[5]["time"] = raw[4]["time"]
    path.write_text(json.dumps(raw))
    with pytest.raises(SourceError, match="repeats") as info:
        wam_log.open_recording(path)
    assert info.value.where == "sample 5"
    raw[5]["time"] = float("nan")
    path.write_text(json.dumps(raw))
    with pytest.raises(SourceError, match="NaN") as info:
        wam_log.open_recording(path)
    assert info.value.where == "sample 5"


def test_json_ragged_sample_and_missing_velocity(tmp_path: Path) -> None:
    path = write_wam_json(tmp_path / "w.json", n=20)
    raw = json.loads(path.read_text())
    for s in raw:
        del s["velocity"]
    path.write_text(json.dumps(raw))
    j = wam_log.open_recording(path).joints
    assert j.velocity.shape == (20, 7) and np.all(np.isnan(j.velocity))
    raw[3]["effort"] = raw[3]["effort"][:6]
    path.write_text(json.dumps(raw))
    with pytest.raises(SourceError, match="6 values, expected 7") as info:
        wam_log.open_recording(path)
    assert info.value.where == "sample 3"


def test_csv_time_goes_back_names_line(tmp_path: Path) -> None:
    path = write_barrett_csv(tmp_path / "log.csv", n=100, header=True)
    _edit_csv_time(path, 31, "0.01")  # line 31 holds row 30 (t = 0.060 s) after the header
    with pytest.raises(SourceError, match="goes back") as info:
        wam_log.open_recording(path)
    assert info.value.where == "line 31"


def test_csv_negative_time_names_line(tmp_path: Path) -> None:
    path = write_barrett_csv(tmp_path / "log.csv", n=10)
    _edit_csv_time(path, 1, "-0.002")
    with pytest.raises(SourceError, match="negative") as info:
        wam_log.open_recording(path)
    assert info.value.where == "line 1"


def test_csv_column_count_mismatch(tmp_path: Path) -> None:
    path = write_barrett_csv(tmp_path / "log.csv", n=10)
    lines = path.read_text().splitlines()
    lines[6] = lines[6].rsplit(",", 1)[0]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(SourceError, match="28 columns, expected 29") as info:
        wam_log.open_recording(path)
    assert info.value.where == "line 7"


def test_csv_second_header_generated(tmp_path: Path) -> None:
    first = write_barrett_csv(tmp_path / "a.csv", n=20)
    second = write_barrett_csv(tmp_path / "b.csv", n=20, header=True)
    both = tmp_path / "both.csv"
    both.write_text(first.read_text() + second.read_text())
    with pytest.raises(SourceError, match="second header found at line 21") as info:
        wam_log.open_recording(both)
    assert info.value.where == "line 22"


def test_csv_unknown_layout_and_wrong_profile(tmp_path: Path) -> None:
    odd = tmp_path / "odd.csv"
    odd.write_text("0.1,1,2,3\n0.2,1,2,3\n")
    with pytest.raises(SourceError, match="4 columns fit no shipped profile"):
        wam_log.open_recording(odd)
    with pytest.raises(ProfileError, match="json"):
        wam_log.open_recording(odd, profile="wam7_json")


# --- detection ---------------------------------------------------------------------------------


def test_detect_true_and_false(tmp_path: Path) -> None:
    cases = {
        "dump.json": ('[{"time": 1.0, "position": [0.0]}]', True),
        "obj.json": ('  {"samples": [{"time": 1, "position": [0]}]}', True),
        "other.json": ('{"fps": 30}', False),
        "numeric.csv": ("0.002,1,2,3\n", True),
        "header.txt": ("Time, JointPosition, JointVelocity\n1,2,3\n", True),
        "names.csv": ("name,age\nbob,3\n", False),
        "notes.txt": ("hello world\n", False),
        "clip.mp4": ("0.1,2,3\n", False),
    }
    for name, (text, expected) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        assert wam_log.detect(path) is expected, name
    (tmp_path / "fake.bag").write_bytes(b"#ROSBAG V2.0\nnot really")
    assert not wam_log.detect(tmp_path / "fake.bag")
    assert not wam_log.detect(tmp_path / "missing.json")


def test_csv_garbage_row_mid_file(tmp_path: Path) -> None:
    path = write_barrett_csv(tmp_path / "log.csv", n=10)
    lines = path.read_text().splitlines()
    lines[4] = "oops," + lines[4].split(",", 1)[1]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(SourceError, match="non-numeric") as info:
        wam_log.open_recording(path)
    assert info.value.where == "line 5"


def _write_joint_state_bag(path: Path, topics: tuple[str, ...], stamps_s: list[int]) -> Path:
    """A small ROS1 bag with JointState messages on ``topics`` (stamp 0 -> bag time used)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    JointState, Header, Time = (store.types[n] for n in (
        "sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    with Writer(path) as writer:
        for topic in topics:
            conn = writer.add_connection(topic, JointState.__msgtype__, typestore=store)
            for i, sec in enumerate(stamps_s):
                msg = JointState(header=Header(seq=i, stamp=Time(sec=sec, nanosec=0), frame_id=""),
                                 name=["a", "b"], position=np.array([0.1 * i, 0.2]),
                                 velocity=np.array([], dtype=np.float64), effort=np.array([1.0, 2.0]))
                writer.write(conn, (100 + i) * 10**9, store.serialize_ros1(msg, JointState.__msgtype__))
    return path


def test_bag_stamp_fallback_and_topic_choice(tmp_path: Path) -> None:
    one = _write_joint_state_bag(tmp_path / "one.bag", ("/wam/joint_states",), [0, 0, 0])
    assert wam_log.detect(one)
    j = wam_log.open_recording(one).joints
    assert j.timestamp_ns.tolist() == [100 * 10**9, 101 * 10**9, 102 * 10**9]  # bag time
    assert j.names == ("a", "b") and np.all(np.isnan(j.velocity)) and j.effort[0].tolist() == [1.0, 2.0]
    two = _write_joint_state_bag(tmp_path / "two.bag", ("/a/joint_states", "/b/joint_states"), [5, 6])
    with pytest.raises(SourceError, match="/a/joint_states, /b/joint_states"):
        wam_log.open_recording(two)
    prof = tmp_path / "pick.toml"
    prof.write_text('kind = "wam_log"\nformat = "bag"\ntopic = "/b/joint_states"\n')
    rec = wam_log.open_recording(two, profile=str(prof))
    assert rec.joints.timestamp_ns.tolist() == [5 * 10**9, 6 * 10**9]
    back = _write_joint_state_bag(tmp_path / "back.bag", ("/js",), [5, 7, 6])
    with pytest.raises(SourceError, match="goes back") as info:
        wam_log.open_recording(back)
    assert info.value.where == "message 2"
