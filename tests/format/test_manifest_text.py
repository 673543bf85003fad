"""The manifest's text is the JSON of the whole Manifest (oracle: ``json.dumps(dataclasses.asdict(...))``)."""

from __future__ import annotations

import json
from dataclasses import asdict, fields

from rsdata.format.manifest import EpisodeEntry, FileEntry, Manifest, manifest_text


def entry(k: int) -> EpisodeEntry:
    files = {"streams.mcap": FileEntry(10 + k, "ab" * 32), "frames.parquet": FileEntry(7, "cd" * 32)}
    return EpisodeEntry(f"ep{k}", f"episodes/ep{k}.r1", 1, f"/data/ä {k}.bag", "realsense-ros1", 5, 6, "ef" * 32,
                        {"codec": "jpeg", "nested": {"a": [1, 2]}}, files)


def test_the_text_reads_back_as_the_manifest_it_was_made_from() -> None:
    for n in (0, 1, 3):
        m = Manifest(episodes=[entry(k) for k in range(n)], splits={"stream": {"episodes": ["ep0"], "rules": "r"}} if n else {})
        text = manifest_text(m)
        assert json.loads(text) == json.loads(json.dumps(asdict(m)))


def test_every_manifest_field_is_written() -> None:
    assert set(json.loads(manifest_text(Manifest()))) == {f.name for f in fields(Manifest)}


def test_one_episode_a_line() -> None:
    lines = manifest_text(Manifest(episodes=[entry(k) for k in range(4)])).splitlines()
    assert sum(1 for line in lines if line.lstrip().startswith('{"id": "ep')) == 4


def test_an_episode_line_holds_the_fields_written_out_by_hand() -> None:
    """Hand-written oracle: the line of one episode, field by field as docs/format.md names them."""
    line = next(x for x in manifest_text(Manifest(episodes=[entry(1)])).splitlines() if '"id": "ep1"' in x)
    assert json.loads(line.strip().rstrip(",")) == {
        "id": "ep1", "dir": "episodes/ep1.r1", "revision": 1, "source": "/data/ä 1.bag", "source_kind": "realsense-ros1",
        "source_size": 5, "source_mtime_ns": 6, "source_sha256": "ef" * 32,
        "options": {"codec": "jpeg", "nested": {"a": [1, 2]}},
        "files": {"streams.mcap": {"bytes": 11, "sha256": "ab" * 32}, "frames.parquet": {"bytes": 7, "sha256": "cd" * 32}},
    }
