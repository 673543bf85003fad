"""The canonical label file round-trips segment lists and reports bad lines at their line."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from rsdata.annotations.canonical import HEADER, read_canonical, read_canonical_text, write_canonical
from rsdata.annotations.iit_v2c import parse_iit_v2c
from rsdata.annotations.records import Segment
from rsdata.annotations.rs_rgbd import parse_rs_rgbd_text
from rsdata.errors import SourceError

FIXTURES = Path(__file__).resolve().parents[2].parent / "shared" / "fixtures"
needs_fixtures = pytest.mark.skipif(
    not FIXTURES.is_dir(), reason="../shared/fixtures is absent: real-fixture test skipped"
)
EPISODE = "wam_unknown_water_plasticbottle1_glasscup3"


def seg(start: int, end: int, text: str, *more: str, type: str = "command", clip: str = "") -> Segment:
    return Segment(start, end, type, text, (text, *more), "", 0, EPISODE, clip)


SEGMENTS = [
    seg(0, 45, "none"),
    seg(46, 120, "wam grasp plastic_bottle", "wam hold plastic_bottle"),
    seg(121, 300, "wam pour cold_water from plastic_bottle to glass_cup"),
    seg(0, 300, "plastic_bottle hasMaterial plastic", "plastic_bottle isGraspableBy wam", type="kb"),
    seg(301, 309, "garbage", clip="7"),
]


def comparable(segments: tuple[Segment, ...] | list[Segment]) -> list[tuple[object, ...]]:
    return [(s.episode, s.start, s.end, s.type, s.text, s.alternatives, s.clip) for s in segments]


def test_round_trip(tmp_path: Path) -> None:
    path = write_canonical(tmp_path / "labels.tsv", {EPISODE: SEGMENTS, "other": [seg(0, 1, "none")]})
    text = path.read_text(encoding="utf-8")
    assert text.startswith(HEADER + "\n# episode\t")
    assert f"{EPISODE}\t46\t120\tcommand\twam grasp plastic_bottle\twam hold plastic_bottle\n" in text
    assert f"{EPISODE}\t301\t309\tcommand\tgarbage\t\t7\n" in text
    result = read_canonical(path)
    assert result.findings == ()
    expected = [*SEGMENTS, replace(seg(0, 1, "none"), episode="other")]
    assert comparable(result.segments) == comparable(expected)
    assert [s.line for s in result.segments] == [3, 4, 5, 6, 7, 8]
    assert {s.source for s in result.segments} == {str(path)}
    assert list(result.by_episode()) == [EPISODE, "other"]
    again = write_canonical(tmp_path / "again.tsv", result.by_episode())
    assert again.read_text(encoding="utf-8") == text


def test_round_trip_from_an_rs_rgbd_file(tmp_path: Path) -> None:
    parsed = parse_rs_rgbd_text(
        "0, 10\nnone\n\n11, 20\nwamarm empty_move, wam move empty\n", "c.txt", "command", "ep"
    )
    back = read_canonical(write_canonical(tmp_path / "l.tsv", parsed.by_episode()))
    assert comparable(back.segments) == comparable(parsed.segments)


@needs_fixtures
def test_round_trip_of_the_iit_v2c_test_split(tmp_path: Path) -> None:
    parsed = parse_iit_v2c(
        FIXTURES / "TranThanhTuan2509+revised_video2command" / "train_test_split" / "test.txt"
    )
    back = read_canonical(write_canonical(tmp_path / "test.tsv", parsed.by_episode()))
    assert back.findings == ()
    assert sorted(comparable(back.segments)) == sorted(comparable(parsed.segments))
    assert len(back.segments) == 3_301


# name -> (text, [(check, line)])
BROKEN = {
    "columns": (f"{HEADER}\nep\t0\t10\tcommand\n", [("columns", 2)]),
    "non_numeric": ("ep\tzero\t10\tcommand\tnone\n", [("bad-range", 1)]),
    "reversed": ("# comment\n\nep\t10\t0\tcommand\tnone\n", [("bad-range", 3)]),
    "negative": ("ep\t-1\t0\tcommand\tnone\n", [("bad-range", 1)]),
    "empty_text": ("ep\t0\t1\tcommand\t \n", [("empty-field", 1)]),
    "overlap": (
        "ep\t0\t10\tcommand\tnone\nep\t5\t20\tcommand\tnone\nep\t5\t20\taction\tpour\n",
        [("overlap", 2)],
    ),
    "duplicate": (
        "ep\t0\t10\tcommand\tnone\nother\t0\t10\tcommand\tnone\nep\t0\t10\tcommand\tnone\n",
        [("duplicate-range", 3)],
    ),
    "version": ("# rsdata labels 2\nep\t0\t1\tcommand\tnone\n", [("format-version", 1)]),
    "binary": (b"ep\t0\t1\tcommand\tnone\n\xff\xfe\n", [("binary", 2)]),
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_lines(name: str) -> None:
    text, expected = BROKEN[name]
    result = read_canonical_text(text, name)
    assert [(f.check, f.line) for f in result.findings] == expected


def test_the_writer_refuses_what_cannot_round_trip(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="tab or line break"):
        write_canonical(tmp_path / "x.tsv", {"ep": [seg(0, 1, "wam\tgrasp")]})
    with pytest.raises(ValueError, match="'|'"):
        write_canonical(tmp_path / "x.tsv", {"ep": [seg(0, 1, "a", "b|c")]})
    with pytest.raises(ValueError, match="start <= end"):
        write_canonical(tmp_path / "x.tsv", {"ep": [seg(5, 1, "none")]})
    assert not (tmp_path / "x.tsv").exists()
    assert list(tmp_path.iterdir()) == []  # no temp file left behind


def test_an_unreadable_file_raises_source_error(tmp_path: Path) -> None:
    with pytest.raises(SourceError):
        read_canonical(tmp_path / "absent.tsv")
