"""The dataset manifest: format version, creator, episodes and per-file sha256.

The manifest is the commit point of every write. It is replaced atomically
(write a temporary file, fsync, rename), so a reader sees either the old or the
new list of episodes, never a half-written one.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rsdata import __version__
from rsdata.errors import DatasetError, UnsafeDatasetError, no_such
from rsdata.format.atomic import atomic_write
from rsdata.format.layout import EPISODES, LOCK, MANIFEST, episode_dir_name, is_episode_id, is_plain_name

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
    """Read and check the manifest of ``dataset``: its schema, then that every path it names stays inside.

    A damaged manifest is one :class:`DatasetError` naming the file and the key
    (``manifest.json: episodes[3].files: expected an object``); one that points
    outside the dataset (``..``, an absolute ``dir``, a symlinked ``episodes/``,
    an episode folder that is a link, a listed file linking out) is an
    :class:`UnsafeDatasetError`, raised before anything it names is read or written.
    """
    path = dataset / MANIFEST
    if not path.exists() and not path.is_symlink():
        if not dataset.exists() and not dataset.is_symlink():
            raise DatasetError(no_such(dataset, "dataset folder"), dataset)
        raise DatasetError("not an rsdata dataset (no manifest.json)", dataset)
    root = dataset.resolve()
    _check_inside(root, path, MANIFEST, path)
    raw = _load_json(path)
    manifest = _parse(raw, path)
    check_containment(dataset, manifest)
    return manifest


def check_containment(dataset: Path, manifest: Manifest) -> None:
    """Refuse (:class:`UnsafeDatasetError`) a dataset whose files or folders lead outside it.

    rsdata makes no symlinks, so a link where it keeps its own files (``episodes/``,
    an episode folder, ``.lock``) is refused outright; a listed file that is a link
    must resolve inside the dataset.
    """
    path = dataset / MANIFEST
    root = dataset.resolve()
    for name in (EPISODES, LOCK):
        if (dataset / name).is_symlink():
            raise UnsafeDatasetError(f"{name} is a symbolic link (to {os.readlink(dataset / name)}); "
                                     "rsdata never makes one: refusing an unsafe dataset", path)
    for i, e in enumerate(manifest.episodes):
        folder = dataset / e.dir
        if folder.is_symlink():
            raise UnsafeDatasetError(f"episodes[{i}].dir: {e.dir} is a symbolic link (to {os.readlink(folder)}); "
                                     "rsdata never makes one: refusing an unsafe dataset", path)
        for name in e.files:
            if (folder / name).is_symlink():
                _check_inside(root, folder / name, f"episodes[{i}].files.{name}", path)


def _check_inside(root: Path, target: Path, where: str, manifest: Path) -> None:
    resolved = target.resolve()
    if resolved != root and root not in resolved.parents:
        raise UnsafeDatasetError(f"{where}: {target.name} is a link to {resolved}, outside the dataset: "
                                 "refusing an unsafe dataset", manifest)


def _load_json(path: Path) -> Any:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DatasetError(f"manifest cannot be read: {exc.strerror or exc}", path) from exc
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"manifest is not UTF-8 text (byte {exc.start})", path) from exc
    try:
        return json.loads(text, object_pairs_hook=_no_duplicate_keys, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"manifest is not valid JSON: {exc.msg}", path, f"line {exc.lineno}, column {exc.colno}") from exc
    except _SchemaProblem as exc:
        raise DatasetError(f"manifest is not valid JSON: {exc}", path) from exc
    except RecursionError as exc:
        raise DatasetError("manifest is not valid JSON: nested too deeply", path) from exc


class _SchemaProblem(ValueError):
    """A problem found while decoding, before the key path is known."""


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _SchemaProblem(f"duplicate key {key!r}")
        out[key] = value
    return out


def _no_constant(name: str) -> Any:
    raise _SchemaProblem(f"{name} is not a JSON number")


_KINDS: dict[type, str] = {str: "a string", int: "an integer", dict: "an object", list: "a list"}


def _want(value: Any, kind: type, where: str, path: Path) -> Any:
    """``value`` if it is of ``kind`` (``bool`` is not an integer), else a located error."""
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise DatasetError(f"{where}: expected {_KINDS[kind]}, found {_json_kind(value)}", path)
    return value


def _json_kind(value: Any) -> str:
    names = {bool: "true/false", int: "an integer", float: "a number", str: "a string", list: "a list",
             dict: "an object", type(None): "null"}
    return names.get(type(value), type(value).__name__)


def _field(obj: dict[str, Any], key: str, kind: type, where: str, path: Path, default: Any = ...) -> Any:
    if key not in obj:
        if default is ...:
            raise DatasetError(f"{where}: missing key {key!r}" if where else f"missing key {key!r}", path)
        return default
    return _want(obj[key], kind, f"{where}.{key}" if where else key, path)


_EPISODE_FIELDS: dict[str, type] = {
    "id": str, "dir": str, "revision": int, "source": str, "source_kind": str, "source_size": int,
    "source_mtime_ns": int, "source_sha256": str, "options": dict, "files": dict,
}


def _parse(raw: Any, path: Path) -> Manifest:
    """The manifest from its JSON, every type, required key and name checked."""
    top = _want(raw, dict, "top level", path)
    fmt = _field(top, "format", str, "", path)
    if fmt != FORMAT_NAME:
        raise DatasetError(f"format: manifest format is {fmt!r}, not {FORMAT_NAME!r}", path)
    version = _field(top, "format_version", int, "", path)
    if version > FORMAT_VERSION:
        raise DatasetError(
            f"dataset format version {version} is newer than this rsdata ({FORMAT_VERSION}); upgrade rsdata", path
        )
    if version < 1:
        raise DatasetError(f"format_version: {version} is not a format version (1..{FORMAT_VERSION})", path)
    raw_episodes = _field(top, "episodes", list, "", path)
    episodes = [_episode(e, f"episodes[{i}]", path) for i, e in enumerate(raw_episodes)]
    seen: dict[str, int] = {}
    for i, e in enumerate(episodes):
        if e.id in seen:
            raise DatasetError(f"episodes[{i}].id: duplicate episode id {e.id!r} (also episodes[{seen[e.id]}])", path)
        seen[e.id] = i
    splits = _field(top, "splits", dict, "", path, {})
    for name, split in splits.items():
        _want(split, dict, f"splits.{name}", path)
        for j, member in enumerate(_field(split, "episodes", list, f"splits.{name}", path, [])):
            _want(member, str, f"splits.{name}.episodes[{j}]", path)
    return Manifest(
        format=fmt,
        format_version=version,
        creator=_field(top, "creator", str, "", path, ""),
        created=_field(top, "created", str, "", path, ""),
        updated=_field(top, "updated", str, "", path, ""),
        episodes=episodes,
        splits=dict(splits),
    )


def _episode(raw: Any, where: str, path: Path) -> EpisodeEntry:
    e = _want(raw, dict, where, path)
    unknown = sorted(set(e) - set(_EPISODE_FIELDS))
    if unknown:
        raise DatasetError(f"{where}: unknown key {unknown[0]!r}", path)
    values = {key: _field(e, key, kind, where, path) for key, kind in _EPISODE_FIELDS.items()}
    if not is_episode_id(values["id"]):
        raise DatasetError(f"{where}.id: {values['id']!r} is not an episode id (lower-case letters, digits, _ and -)", path)
    if values["revision"] < 1:
        raise DatasetError(f"{where}.revision: {values['revision']} is not a revision (1 or more)", path)
    for key in ("source_size", "source_mtime_ns"):
        if values[key] < 0:
            raise DatasetError(f"{where}.{key}: {values[key]} is negative", path)
    _check_dir(values["dir"], values["id"], values["revision"], f"{where}.dir", path)
    files = {}
    for name, meta in values["files"].items():
        place = f"{where}.files.{name}"
        if not is_plain_name(name):
            raise UnsafeDatasetError(f"{where}.files: {name!r} is not a plain file name (it names a path"
                                     f"{' outside the episode folder' if '..' in name or name.startswith('/') else ''}): "
                                     "refusing an unsafe dataset", path)
        _want(meta, dict, place, path)
        extra = sorted(set(meta) - {"bytes", "sha256"})
        if extra:
            raise DatasetError(f"{place}: unknown key {extra[0]!r}", path)
        size = _field(meta, "bytes", int, place, path)
        digest = _field(meta, "sha256", str, place, path)
        if size < 0:
            raise DatasetError(f"{place}.bytes: {size} is negative", path)
        files[name] = FileEntry(bytes=size, sha256=digest)
    return EpisodeEntry(**{**values, "files": files})


def _check_dir(value: str, episode: str, revision: int, where: str, path: Path) -> None:
    """An episode's ``dir`` must be exactly ``episodes/<id>.r<revision>``, the folder rsdata names."""
    parts = value.replace("\\", "/").split("/")
    if value.startswith(("/", "\\")) or (len(value) > 1 and value[1] == ":") or ".." in parts:
        raise UnsafeDatasetError(f"{where}: {value!r} points outside the dataset: refusing an unsafe dataset", path)
    expected = f"{EPISODES}/{episode_dir_name(episode, revision)}"
    if value != expected:
        raise UnsafeDatasetError(
            f"{where}: {value!r} is not {expected!r}, the folder rsdata names for this id and revision: "
            "refusing an unsafe dataset", path
        )


def manifest_text(manifest: Manifest) -> str:
    """The manifest as JSON: the top-level keys indented, one episode a line.

    ``json.dumps(..., indent=2)`` of the whole manifest runs json's pure-Python
    encoder over every file entry of every episode, at each commit: for a dataset
    of thousands of episodes that is most of a commit. Each episode is dumped by
    the C encoder from plain dicts instead; the JSON read back is the same.
    """
    top = {f: getattr(manifest, f) for f in ("format", "format_version", "creator", "created", "updated")}
    lines = [json.dumps(_plain(e), ensure_ascii=False) for e in manifest.episodes]
    episodes = "[\n    " + ",\n    ".join(lines) + "\n  ]" if lines else "[]"
    splits = json.dumps(manifest.splits, indent=2, ensure_ascii=False).replace("\n", "\n  ")
    head = json.dumps(top, indent=2, ensure_ascii=False)[:-2]
    return f'{head},\n  "episodes": {episodes},\n  "splits": {splits}\n}}\n'


def _plain(entry: EpisodeEntry) -> dict[str, Any]:
    """``dataclasses.asdict`` of an entry without its deep copies (the values are JSON-ready already)."""
    out = {f: getattr(entry, f) for f in _EPISODE_FIELDS}
    out["files"] = {name: {"bytes": f.bytes, "sha256": f.sha256} for name, f in entry.files.items()}
    return out


def write_manifest(dataset: Path, manifest: Manifest) -> None:
    """Atomically replace the manifest of ``dataset``."""
    manifest.updated = datetime.now(UTC).isoformat(timespec="seconds")
    manifest.creator = f"rsdata {__version__}"
    text = manifest_text(manifest)
    atomic_write(dataset / MANIFEST, text)  # a unique temporary name: a planted link is never written through
