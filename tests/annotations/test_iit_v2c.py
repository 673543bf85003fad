"""IIT-V2C: the real split and subtitle files parse completely; broken blocks give findings at their lines."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import pytest

from rsdata.annotations.iit_v2c import GARBAGE, parse_iit_v2c, parse_iit_v2c_text, split_clip_id, words
from rsdata.annotations.records import Segment
from rsdata.errors import SourceError

FIXTURES = Path(__file__).resolve().parents[2].parent / "shared" / "fixtures"
V2C = FIXTURES / "TranThanhTuan2509+revised_video2command"
needs_fixtures = pytest.mark.skipif(
    not FIXTURES.is_dir(), reason="../shared/fixtures is absent: real-fixture test skipped"
)

GOOD = "P03_cam01_P03_cereals_1\n0 45\ngarbage\n\nP03_cam01_P03_cereals_2\n45 60\nlefthand reach cabinet\n\n"

CORPUS: dict[str, tuple[str | bytes, list[tuple[str, int]], int]] = {
    "bad_clip_id": ("P03cereals\n0 45\ngarbage\n\n" + GOOD, [("bad-clip-id", 1)], 2),
    "bad_range": (
        GOOD + "P03_cam01_P03_cereals_3\n60, 75\nlefthand open cabinet\n\n",
        [("bad-range", 10)],
        2,
    ),
    "reversed_range": (
        GOOD + "P03_cam01_P03_cereals_3\n75 60\nlefthand open cabinet\n\n",
        [("bad-range", 10)],
        2,
    ),
    "empty_range": (
        GOOD + "P03_cam01_P03_cereals_3\n60 60\nlefthand open cabinet\n\n",
        [("bad-range", 10)],
        2,
    ),
    "truncated": (GOOD + "P03_cam01_P03_cereals_3\n60 75\n", [("truncated-record", 9)], 2),
    "missing_command": ("P03_cam01_P03_cereals_1\n0 45\n\n" + GOOD, [("missing-text", 1)], 2),
    "missing_separator": (GOOD.replace("garbage\n\n", "garbage\n"), [("missing-separator", 4)], 2),
    "duplicate_clip": (GOOD + GOOD, [("duplicate-clip", 9), ("duplicate-clip", 13)], 4),
    "binary": (GOOD.encode() + b"\x00\x01\x02garbage", [("binary", 9)], 2),
    "empty": ("", [("empty-file", 1)], 0),
}


def test_blocks_become_inclusive_command_segments() -> None:
    result = parse_iit_v2c_text(GOOD, "cereals.fid")
    assert result.findings == ()
    assert result.segments[1] == Segment(
        45,
        59,
        "command",
        "lefthand reach cabinet",
        ("lefthand reach cabinet",),
        "cereals.fid",
        5,
        "P03_cam01_P03_cereals",
        "2",
        7,
    )
    assert [(s.start, s.end) for s in parse_iit_v2c_text(GOOD, end_exclusive=False).segments] == [
        (0, 45),
        (45, 60),
    ]
    assert split_clip_id("P45_webcam01_P45_juice_22") == ("P45_webcam01_P45_juice", "22")
    assert split_clip_id("no-number") is None


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_corpus_of_broken_blocks(name: str) -> None:
    content, expected, kept = CORPUS[name]
    result = parse_iit_v2c_text(content, name)
    assert [(f.check, f.line) for f in result.findings] == expected
    assert len(result.segments) == kept


def test_an_unreadable_file_raises_source_error(tmp_path: Path) -> None:
    with pytest.raises(SourceError):
        parse_iit_v2c(tmp_path / "train.txt")


@needs_fixtures
def test_both_split_files_parse_completely() -> None:
    train = parse_iit_v2c(V2C / "train_test_split" / "train.txt")
    test = parse_iit_v2c(V2C / "train_test_split" / "test.txt")
    assert train.findings == () and test.findings == ()
    assert (len(train.segments), len(test.segments)) == (7_699, 3_301)
    assert len(train.segments) + len(test.segments) == 11_000
    assert len(words(train)) == 131
    assert len({s.text for s in train.segments}) == 1_114
    assert Counter(s.text for s in train.segments)[GARBAGE] == 685
    assert len({s.episode for s in train.segments}) == 419
    assert len({s.episode for s in test.segments}) == 416
    first = train.segments[0]
    assert (first.episode, first.clip, first.start, first.end, first.text, first.line) == (
        "P45_webcam01_P45_juice",
        "22",
        1638,
        1671,
        "garbage",
        1,
    )
    assert all(s.start <= s.end for s in (*train.segments, *test.segments))


@needs_fixtures
def test_subtitle_files_use_the_same_blocks() -> None:
    cereals = parse_iit_v2c(V2C / "subtitle" / "l30_srt" / "P03_cam01_P03_cereals.fid")
    coffee = parse_iit_v2c(V2C / "subtitle" / "l30_srt" / "P03_cam01_P03_coffee.fid")
    assert cereals.findings == () and coffee.findings == ()
    assert (len(cereals.segments), len(coffee.segments)) == (25, 22)
    assert {s.episode for s in cereals.segments} == {"P03_cam01_P03_cereals"}
    assert [(s.clip, s.start, s.end, s.text) for s in cereals.segments[:2]] == [
        ("1", 0, 44, "garbage"),
        ("2", 45, 59, "lefthand reach cabinet"),
    ]
    clips = cereals.segments
    assert all(b.start == a.end + 1 for a, b in itertools.pairwise(clips))  # half-open source tiles the video
