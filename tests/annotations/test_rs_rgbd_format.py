"""RS-RGBD `semantics/*.txt`: good files parse, a corpus of broken files gives findings at the right lines."""

from __future__ import annotations

from pathlib import Path

import pytest

from rsdata.annotations.records import Segment
from rsdata.annotations.rs_rgbd import episode_of, kb_triples, parse_rs_rgbd, parse_semantics
from rsdata.errors import SourceError

GOOD = (
    "0, 45\nnone\n\n"
    "46, 120\nwam grasp plastic_bottle, wam hold plastic_bottle\n\n"
    "121, 300\nwam pour cold_water from plastic_bottle to glass_cup\n"
)

# name -> (file content, [(check, line), ...] expected, number of good records kept)
CORPUS: dict[str, tuple[str | bytes, list[tuple[str, int]], int]] = {
    "non_numeric_range": ("0, 10\nnone\n\nten, 20\nwam move empty\n\n21, 30\nnone\n", [("bad-range", 4)], 2),
    "reversed_range": ("0, 10\nnone\n\n30, 20\nnone\n", [("bad-range", 4)], 1),
    "negative_range": ("-5, 10\nnone\n\n11, 20\nnone\n", [("bad-range", 1)], 1),
    "space_separated_range": ("0 10\nnone\n\n11, 20\nnone\n", [("bad-range", 1)], 1),
    "overlap": ("0, 10\nnone\n\n5, 20\nwam move empty\n\n21, 30\nnone\n", [("overlap", 4)], 3),
    "overlap_out_of_order": ("50, 60\nnone\n\n0, 10\nnone\n\n55, 70\nnone\n", [("overlap", 7)], 3),
    "duplicate_range": ("0, 10\nnone\n\n0, 10\nwam move empty\n", [("duplicate-range", 4)], 2),
    "truncated_record": ("0, 10\nnone\n\n11, 20\n", [("truncated-record", 4)], 1),
    "truncated_no_newline": ("0, 10\nnone\n\n11, 20", [("truncated-record", 4)], 1),
    "missing_text": ("0, 10\n\n11, 20\nnone\n", [("missing-text", 1)], 1),
    "range_after_range": ("0, 10\n11, 20\nnone\n", [("missing-text", 1)], 1),
    "missing_separator": ("0, 10\nnone\n11, 20\nnone\n\n21, 30\nnone\n", [("missing-separator", 3)], 3),
    "missing_range": ("0, 10\nnone\n\nwam move empty\n\n21, 30\nnone\n", [("bad-range", 4)], 2),
    "empty_file": ("", [("empty-file", 1)], 0),
    "only_blank_lines": ("\n\n  \n", [("empty-file", 1)], 0),
    "binary_garbage": (bytes(range(256)) * 4, [("binary", 1)], 0),
    "nul_after_good_records": (b"0, 10\nnone\n\n11, 20\nno\x00ne\n", [("binary", 5)], 1),
    "latin1_bytes": (b"0, 10\nnone\n\n11, 20\nwam grasp caf\xe9\n", [("binary", 5)], 1),
    "empty_alternative": ("0, 10\nnone, \n", [("empty-alternative", 2)], 1),
}


def write(tmp_path: Path, name: str, content: str | bytes, stem: str = "command") -> Path:
    path = tmp_path / name / "semantics" / f"{stem}.txt"
    path.parent.mkdir(parents=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def test_a_good_file_parses_into_inclusive_segments(tmp_path: Path) -> None:
    path = write(tmp_path, "wam_unknown_water_plasticbottle1_glasscup3", GOOD)
    result = parse_rs_rgbd(path)
    assert result.findings == () and result.ok
    assert [(s.start, s.end, s.line, s.label_line) for s in result.segments] == [
        (0, 45, 1, 2),
        (46, 120, 4, 5),
        (121, 300, 7, 8),
    ]
    second = result.segments[1]
    assert second == Segment(
        46,
        120,
        "command",
        "wam grasp plastic_bottle",
        ("wam grasp plastic_bottle", "wam hold plastic_bottle"),
        str(path),
        4,
        "wam_unknown_water_plasticbottle1_glasscup3",
        "",
        5,
    )
    assert second.frames == 75
    assert episode_of(path) == "wam_unknown_water_plasticbottle1_glasscup3"


def test_crlf_and_bom_are_text(tmp_path: Path) -> None:
    path = write(tmp_path, "ep", b"\xef\xbb\xbf" + GOOD.replace("\n", "\r\n").encode())
    result = parse_rs_rgbd(path)
    assert result.findings == ()
    assert next(s.text for s in result.segments) == "none"


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_corpus_of_broken_files(tmp_path: Path, name: str) -> None:
    content, expected, kept = CORPUS[name]
    path = write(tmp_path, name, content)
    result = parse_rs_rgbd(path)
    assert [(f.check, f.line) for f in result.findings] == expected
    assert len(result.segments) == kept
    assert all(f.file == str(path) and f.message for f in result.findings)
    assert all(f.episode == name for f in result.findings)


def test_overlap_findings_name_the_frame_and_the_other_line(tmp_path: Path) -> None:
    result = parse_rs_rgbd(write(tmp_path, "ep", CORPUS["overlap"][0]))
    (finding,) = result.findings
    assert finding.frame == 5 and "line 1" in finding.message and finding.severity == "error"
    assert finding.hint == "start at 11 or end the other at 4"


def test_kb_items_are_space_separated_triples(tmp_path: Path) -> None:
    text = (
        "0, 45\nplastic_bottle hasMaterial plastic, plastic_bottle isGraspableBy wam\n\n"
        "46, 50\nplastic_bottle\n"
    )
    path = write(tmp_path, "ep", text, stem="kb")
    result = parse_rs_rgbd(path)
    assert [s.type for s in result.segments] == ["kb", "kb"]
    assert kb_triples(result.segments[0]) == (
        ("plastic_bottle", "hasMaterial", "plastic"),
        ("plastic_bottle", "isGraspableBy", "wam"),
    )
    assert [(f.check, f.line, f.severity) for f in result.findings] == [("kb-triple", 5, "warning")]
    assert kb_triples(result.segments[1]) == ()


def test_a_semantics_folder_parses_every_type(tmp_path: Path) -> None:
    write(tmp_path, "ep", GOOD)
    (tmp_path / "ep" / "semantics" / "action.txt").write_text("0, 300\npour\n", encoding="utf-8")
    result = parse_semantics(tmp_path / "ep")
    assert sorted({s.type for s in result.segments}) == ["action", "command"]
    assert {s.episode for s in result.segments} == {"ep"}
    assert parse_semantics(tmp_path / "ep", episode="task/ep").segments[0].episode == "task/ep"


def test_an_unreadable_file_raises_source_error(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="cannot read annotation file"):
        parse_rs_rgbd(tmp_path / "missing" / "semantics" / "command.txt")
    with pytest.raises(SourceError):
        parse_rs_rgbd(tmp_path)  # a folder
