"""The dataset manifest: format version, creator, episodes and per-file sha256.

The manifest is the commit point of every write. It is replaced atomically
(write a temporary file, fsync, rename), so a reader sees either the old or the
new list of episodes, never a half-written one.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rsdata import __version__
from rsdata.errors import DatasetError
from rsdata.format.layout import MANIFEST

FORMAT_NAME = "rsdata"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class FileEntry:
    """One file of an episode folder with its size and content hash."""

    bytes: int
    sha256: str


@dataclass(frozen=True)
class EpisodeEntry:
    """One committed episode: where it lives and what it was made from."""

    id: str
    dir: str
    revision: int
    source: str
    source_kind: str
    source_size: int
    source_mtime_ns: int
    source_sha256: str
    options: dict[str, Any]
    files: dict[str, FileEntry]


@dataclass
class Manifest:
    """The whole manifest; episodes keep insertion order."""

    format: str = FORMAT_NAME
    format_version: int = FORMAT_VERSION
    creator: str = f"rsdata {__version__}"
    created: str = field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))
    updated: str = ""
    episodes: list[EpisodeEntry] = field(default_factory=list)
    # Named splits: name -> {"episodes": [...], "rules": rules file, "rules_sha256": ...}; written by `rsdata splits`.
    splits: dict[str, dict[str, Any]] = field(default_factory=dict)

    def get(self, episode: str) -> EpisodeEntry | None:
        """The entry of ``episode`` or ``None``."""
        return next((e for e in self.episodes if e.id == episode), None)

    def put(self, entry: EpisodeEntry) -> None:
        """Add or replace the entry of ``entry.id`` in place."""
        for i, existing in enumerate(self.episodes):
            if existing.id == entry.id:
                self.episodes[i] = entry
                return
        self.episodes.append(entry)


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's content."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def source_fingerprint(path: Path) -> tuple[int, int]:
    """(size, mtime_ns) of a file, or summed sizes and latest mtime of a folder's files."""
    if path.is_file():
        st = path.stat()
        return st.st_size, st.st_mtime_ns
    files = [p.stat() for p in path.rglob("*") if p.is_file()]
    return sum(s.st_size for s in files), max((s.st_mtime_ns for s in files), default=0)


def source_sha256(path: Path) -> str:
    """Content hash of a source file, or of a folder's file names and contents."""
    if path.is_file():
        return sha256_file(path)
    digest = hashlib.sha256()
    for p in sorted(q for q in path.rglob("*") if q.is_file()):
        digest.update(str(p.relative_to(path)).encode() + b"\0" + sha256_file(p).encode())
    return digest.hexdigest()


def read_manifest(dataset: Path) -> Manifest:
    """Read and check the manifest of ``dataset``."""
    path = dataset / MANIFEST
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError("not an rsdata dataset (no manifest.json)", dataset) from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"manifest is not valid JSON: {exc.msg}", path, f"line {exc.lineno}") from None
    if raw.get("format") != FORMAT_NAME:
        raise DatasetError(f"manifest format is {raw.get('format')!r}, not {FORMAT_NAME!r}", path)
    if raw.get("format_version", 0) > FORMAT_VERSION:
        raise DatasetError(
            f"dataset format version {raw['format_version']} is newer than this rsdata "
            f"({FORMAT_VERSION}); upgrade rsdata",
            path,
        )
    try:
        episodes = [
            EpisodeEntry(**{**e, "files": {k: FileEntry(**v) for k, v in e["files"].items()}})
            for e in raw.get("episodes", [])
        ]
    except (TypeError, KeyError) as exc:
        raise DatasetError(f"manifest episode entry is malformed: {exc}", path) from None
    return Manifest(
        format=raw["format"],
        format_version=raw["format_version"],
        creator=raw.get("creator", ""),
        created=raw.get("created", ""),
        updated=raw.get("updated", ""),
        episodes=episodes,
        splits=dict(raw.get("splits", {})),
    )


def write_manifest(dataset: Path, manifest: Manifest) -> None:
    """Atomically replace the manifest of ``dataset``."""
    manifest.updated = datetime.now(UTC).isoformat(timespec="seconds")
    manifest.creator = f"rsdata {__version__}"
    path = dataset / MANIFEST
    tmp = path.with_name(f".{MANIFEST}.{os.getpid()}.tmp")
    text = json.dumps(asdict(manifest), indent=2, sort_keys=False) + "\n"
    with tmp.open("w") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)
    fsync_dir(dataset)


def fsync_dir(path: Path) -> None:
    """Make a rename inside ``path`` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
