"""Seed sources of the fuzz suite: generated ones (always) and the real fixtures (when present), and the mutations.

Generated seeds are small (a few 64x48 frames) so a mutant reads in milliseconds.
Mutations are drawn by hypothesis from positions given as fractions of the seed, so
one strategy fits every file: truncate, flip bits, overwrite header bytes (the
length fields and values of ROS1 record headers, MP4 atom sizes, the sqlite
header), swap two blocks (reorder records), and for text sources swap lines or
samples and write wrong types, NaNs and huge numbers into fields.
"""

from __future__ import annotations

import atexit
import json
import os
import re
import shutil
import struct
import tempfile
from functools import cache
from pathlib import Path

from fixture_paths import FIXTURES, LEROBOT_BAG, LIBREALSENSE_BAG
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st


class Mutant(bytes):
    """Mutated bytes whose repr is the recipe (hypothesis prints draws: a whole bag would flood the report)."""

    what: str

    def __new__(cls, what: str, body: bytes) -> Mutant:
        self = super().__new__(cls, body)
        self.what = what
        return self

    def __repr__(self) -> str:
        return f"<{self.what}: {len(self)} bytes>"

from rsdata.annotations.canonical import write_canonical
from rsdata.annotations.records import Segment
from rsdata.samples.frame_folder import write_frame_folder
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag
from rsdata.samples.realsense_db3 import write_realsense_db3
from rsdata.samples.video import write_video
from rsdata.samples.wam_log import write_barrett_csv, write_wam_json

# Examples per kind: a CI-sized default (the whole suite under a minute on 2 cores); RSDATA_FUZZ_EXAMPLES scales it.
EXAMPLES = int(os.environ.get("RSDATA_FUZZ_EXAMPLES", "12"))
# Derandomised: the same examples on every run, so a failure repeats (hypothesis prints the falsifying draws).
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.data_too_large])

REAL = {
    "ros1_lz4_v3": LIBREALSENSE_BAG,
    "ros1_lz4_v4": LEROBOT_BAG,
    "wam_json": FIXTURES / "amir-noohian+dynamics-estimation/pest_2dof_nogravity/wam_data/state_4.json",
    "wam_csv": FIXTURES / "fahaghverd+wam_hybrid_control/Libbarrett_Computed_Torque_Controller/build/bin/data.csv",
    "wam_bag": FIXTURES / "OSUrobotics+barrett_wam_grasp_capture_host/grasp_manager/data/CD_middle/1/cd_middel_1_1.bag",
    "video_mp4": FIXTURES / "huggingface+lerobot/tests/data/lerobot/xarm_lift_medium/videos/"
    "observation.image_episode_000000.mp4/observation.image_episode_000000.mp4",
    "video_mov": FIXTURES / "dmlc+decord/tests/test_data/video_90.mov",
    "video_corrupted": FIXTURES / "dmlc+decord/tests/test_data/corrupted.mp4",
    "iit_v2c_fid": FIXTURES / "TranThanhTuan2509+revised_video2command/subtitle/l30_srt/P03_cam01_P03_cereals.fid",
    "iit_v2c_train": FIXTURES / "TranThanhTuan2509+revised_video2command/train_test_split/train.txt",
    "lerobot": FIXTURES / "lerobot-0.4.4-written/wam_pour",
}


def real(name: str) -> Path | None:
    """A real fixture file, or ``None`` when the fixtures are absent."""
    path = REAL[name]
    return path if path.is_file() or (name == "lerobot" and path.is_dir()) else None


@cache
def _root() -> Path:
    """One temporary folder for the session's generated seeds, removed when the test process exits."""
    root = Path(tempfile.mkdtemp(prefix="rsdata-fuzz-seeds-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    return root


@cache
def generated(name: str) -> Path:
    """A generated seed (made once per session)."""
    root = _root() / name
    root.mkdir()
    small = {"frames": 3, "width": 64, "height": 48}
    if name.startswith("ros1_"):
        _, compression, version = name.split("_")
        spec = BagSpec(**small, file_version=int(version[1:]), compression=compression, imu=True)
        return write_realsense_bag(root / "rec.bag", spec)
    if name == "db3":
        return write_realsense_db3(root / "rec.db3", frames=3, width=64, height=48, backend="python")
    if name == "video":
        return write_video(root / "clip.mp4", frames=6, fps=10, width=64, height=48)
    if name == "wam_json":
        return write_wam_json(root / "arm.json", n=30)
    if name == "wam_csv":
        return write_barrett_csv(root / "arm.csv", n=30, header=True)
    if name == "frames":
        write_frame_folder(root, frames=4, width=64, height=48)
        return next(p for p in sorted(root.rglob("*_rgb.png"))).parent
    if name == "rs_rgbd":
        folder = generated("frames")
        return next(folder.parent.rglob("semantics"))
    if name == "canonical":
        segs = [Segment(i * 10, i * 10 + 9, "command", f"wam grasp plastic_bottle {i}", (f"wam grasp plastic_bottle {i}",),
                        "x", i + 1) for i in range(3)]
        return write_canonical(root / "labels.tsv", {"ep1": segs[:2], "ep2": segs[2:]})
    raise KeyError(name)


def iit_v2c_excerpt() -> bytes | None:
    """The first 60 clips of the real IIT-V2C train split (the whole file is 434 KB)."""
    path = real("iit_v2c_train")
    if path is None:
        return None
    return b"\n\n".join(path.read_bytes().split(b"\n\n")[:60]) + b"\n"


# -- mutations ------------------------------------------------------------------------------------

_FIELDS = re.compile(rb"(op|conn|size|count|compression|chunk_pos|index_pos|conn_count|chunk_count|ver|time|topic|type)=")
_ATOMS = re.compile(rb"moov|mdat|trak|mdia|minf|stbl|stsz|stco|stsd|avcC|ftyp")
_UINT32 = st.sampled_from([0, 1, 4, 47, 0x7F, 0x80, 0xFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFE, 0xFFFFFFFF])


def header_spots(data: bytes) -> list[int]:
    """Offsets of length fields worth editing: before ROS1 header field names and MP4 atom names, and the sqlite header."""
    spots = [m.start() - 4 for m in _FIELDS.finditer(data) if m.start() >= 4]
    spots += [m.end() for m in _FIELDS.finditer(data)]  # the value after "name="
    spots += [m.start() - 4 for m in _ATOMS.finditer(data) if m.start() >= 4]
    return spots[:5000] or [0]


@st.composite
def mutated(draw: st.DrawFn, data: bytes) -> Mutant:
    """One mutation of ``data`` and its description."""
    n = len(data)
    op = draw(st.sampled_from(["truncate", "flip", "header", "reorder", "header"]))
    if op == "truncate":
        k = draw(st.integers(0, max(0, n - 1)))
        return Mutant(f"truncate at {k}", data[:k])
    out = bytearray(data)
    if op == "flip":
        flips = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 7)), min_size=1, max_size=8))
        for pos, bit in flips:
            out[pos] ^= 1 << bit
        return Mutant(f"flip {flips}", bytes(out))
    if op == "header":
        spots = header_spots(data)
        edits = draw(st.lists(st.tuples(st.sampled_from(spots), _UINT32), min_size=1, max_size=3))
        for pos, value in edits:
            if 0 <= pos <= n - 4:
                out[pos:pos + 4] = struct.pack("<I", value)
        return Mutant(f"header {edits}", bytes(out))
    size = draw(st.integers(1, max(1, min(4096, n // 4))))
    a, b = draw(st.integers(0, max(0, n - size))), draw(st.integers(0, max(0, n - size)))
    if abs(a - b) >= size:
        out[a:a + size], out[b:b + size] = data[b:b + size], data[a:a + size]
    return Mutant(f"swap {size} bytes at {a} and {b}", bytes(out))


_WEIRD = st.sampled_from([None, "x", "", [], {}, True, float("nan"), float("inf"), -1, 0, 10**23, 2**64, -(2**63) - 1,
                          1e308, "1e400", [1, 2], [[1]], "NaN"])


@st.composite
def json_mutant(draw: st.DrawFn, samples: list) -> Mutant:
    """A JSON joint log with a wrong type, NaN, huge number or a reordered/removed sample somewhere."""
    samples = json.loads(json.dumps(samples))  # a deep copy
    i = draw(st.integers(0, len(samples) - 1))
    op = draw(st.sampled_from(["value", "element", "swap", "delete", "key"]))
    if op == "swap":
        j = draw(st.integers(0, len(samples) - 1))
        samples[i], samples[j] = samples[j], samples[i]
        what = f"swap samples {i} and {j}"
    elif op == "delete":
        key = draw(st.sampled_from(["time", "position", "velocity", "effort", "name"]))
        samples[i].pop(key, None)
        what = f"delete {key} of sample {i}"
    elif op == "key":
        samples[i] = draw(_WEIRD)
        what = f"sample {i} replaced"
    else:
        key = draw(st.sampled_from(["time", "position", "velocity", "effort"]))
        value = draw(_WEIRD)
        if op == "element" and isinstance(samples[i].get(key), list) and samples[i][key]:
            samples[i][key][draw(st.integers(0, len(samples[i][key]) - 1))] = value
        else:
            samples[i][key] = value
        what = f"{op} {key} of sample {i} = {value!r}"
    return Mutant(what, json.dumps(samples, allow_nan=True).encode())


_TOKENS = st.sampled_from(["nan", "NaN", "inf", "-inf", "abc", "", "1e400", "-1", "100000000000000000000000",
                           "18446744073709551616", ",", "\t", "0x10", "１２", "\x00", "\ufffd"])


@st.composite
def text_mutant(draw: st.DrawFn, data: bytes, sep: bytes) -> Mutant:
    """A text source with lines swapped or dropped, or a field replaced by a wrong type, NaN or a huge number."""
    lines = data.split(b"\n")
    i = draw(st.integers(0, len(lines) - 1))
    op = draw(st.sampled_from(["field", "field", "swap", "drop", "dup"]))
    if op == "swap":
        j = draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
        return Mutant(f"swap lines {i + 1} and {j + 1}", b"\n".join(lines))
    if op == "drop":
        return Mutant(f"drop line {i + 1}", b"\n".join(lines[:i] + lines[i + 1:]))
    if op == "dup":
        return Mutant(f"repeat line {i + 1}", b"\n".join(lines[:i + 1] + lines[i:]))
    fields = re.split(b"(" + re.escape(sep) + b"|\\s+)", lines[i])
    k = draw(st.integers(0, len(fields) - 1))
    fields[k] = draw(_TOKENS).encode()
    lines[i] = b"".join(fields)
    return Mutant(f"line {i + 1} field {k} = {fields[k]!r}", b"\n".join(lines))


def copy_tree(src: Path, dst: Path) -> Path:
    """A fresh copy of a seed (file or folder) at ``dst``."""
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
    return dst
