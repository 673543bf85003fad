"""Committing to a dataset: the write lock, folder checks, and atomic episode revisions.

Writers never modify a committed episode folder. A new revision is written in
``episodes/.tmp-…`` (made by :func:`make_temp_dir`), fsynced, renamed into place,
and only then listed by an atomic manifest replace; the superseded revision is
deleted last. Every writer (ingest, attach, annotate, features) commits through
:func:`commit_revision`.

Deletion is narrow on purpose: rsdata removes only folders directly in
``episodes/`` named exactly like its own (``<id>.r<N>``, ``.tmp-<id>-<token>``),
that are real folders (never through a symlink), that the manifest does not list,
and that hold its marker file (:data:`~rsdata.format.layout.MADE_MARKER`): written
into every temp folder it creates and into a revision it is about to supersede,
and removed from a revision once the manifest lists it. Anything else in
``episodes/`` is reported (a warning, logged and returned) and left in place.
"""

from __future__ import annotations

import fcntl
import logging
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from rsdata.errors import DatasetError, UnsafeDatasetError
from rsdata.format import layout
from rsdata.format.atomic import fsync_dir
from rsdata.format.manifest import (
    EpisodeEntry,
    FileEntry,
    Manifest,
    read_manifest,
    sha256_file,
    write_manifest,
)

log = logging.getLogger(__name__)

# Fault injection: each hook is called with the name of every commit step as it is reached
# (tests kill the process there). Steps: "temp-written", "temp-fsynced", "renamed",
# "manifest-replaced", "old-deleted"; ingest adds "episode-written", "joints-applied", "labels-applied".
step_hooks: list[Callable[[str], None]] = []


def step(name: str) -> None:
    """Report that commit step ``name`` was reached (a no-op unless a test hook is installed)."""
    for hook in step_hooks:
        hook(name)


LOCK_TIMEOUT_ENV = "RSDATA_LOCK_TIMEOUT"
LOCK_TIMEOUT = 60.0  # seconds a writer waits for another writer before it gives up


def lock_timeout() -> float:
    """How long a writer waits for the lock: ``$RSDATA_LOCK_TIMEOUT`` seconds (0: refuse at once), else 60."""
    raw = os.environ.get(LOCK_TIMEOUT_ENV, "")
    try:
        return max(0.0, float(raw)) if raw.strip() else LOCK_TIMEOUT
    except ValueError as exc:
        raise DatasetError(f"${LOCK_TIMEOUT_ENV} must be a number of seconds, not {raw!r}") from exc


def _holder(handle: Any) -> str:
    """What the lock file says about its holder (``pid N: command``), or ''."""
    try:
        return os.pread(handle.fileno(), 200, 0).decode("utf-8", "replace").strip()
    except OSError:
        return ""


@contextmanager
def dataset_lock(dataset: Path, timeout: float | None = None) -> Iterator[None]:
    """Hold the dataset's write lock, waiting up to ``timeout`` seconds (default :func:`lock_timeout`) for it.

    Writers (ingest, attach, annotate, splits, features, the label workbench) serialise
    here: the second waits while the first commits, then reads the manifest afresh, so
    no update is lost; past the timeout it stops with a clear error and writes nothing.
    The lock is an ``flock`` on ``.lock``: the kernel releases it when its holder exits
    in any way (``kill -9`` included), so a lock is never stale; the holder's pid and
    command, written into the file, are only shown to a writer that waits.
    """
    try:  # never through a planted link: O_NOFOLLOW
        fd = os.open(dataset / layout.LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        handle = os.fdopen(fd, "r+b", buffering=0)
    except OSError as exc:
        raise DatasetError(f"cannot open the dataset for writing: {exc.strerror}", dataset / layout.LOCK) from exc
    wait = lock_timeout() if timeout is None else max(0.0, timeout)
    deadline, told = time.monotonic() + wait, False
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError as exc:
            holder = _holder(handle)
            if time.monotonic() >= deadline:
                handle.close()
                by = f" ({holder})" if holder else ""
                raise DatasetError(f"another rsdata process{by} is writing this dataset; gave up after waiting "
                                   f"{wait:g} s (set ${LOCK_TIMEOUT_ENV} to wait longer)", dataset) from exc
            if not told:
                log.warning("waiting up to %g s for another rsdata process%s writing %s", wait,
                            f" ({holder})" if holder else "", dataset)
                told = True
            time.sleep(min(0.1, max(0.0, deadline - time.monotonic())))
    try:
        os.ftruncate(handle.fileno(), 0)
        os.pwrite(handle.fileno(), f"pid {os.getpid()}: {' '.join(sys.argv[:2])[:150]}\n".encode(), 0)
    except OSError:
        pass  # the note is for people; the lock itself is held
    try:
        yield
    finally:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


def prepare_folder(dataset: Path) -> None:
    """Make sure ``dataset`` is a dataset or a folder a new one may be created in."""
    if dataset.exists() and not dataset.is_dir():
        raise DatasetError("exists and is not a folder", dataset)
    if (dataset / layout.MANIFEST).exists():
        read_manifest(dataset)  # a damaged or unsafe dataset is refused before anything is written
        return
    if layout.episodes_root(dataset).is_symlink():
        raise UnsafeDatasetError("episodes is a symbolic link; rsdata never makes one: refusing an unsafe folder", dataset)
    if dataset.exists() and any(p.name not in (layout.LOCK, layout.EPISODES) for p in dataset.iterdir()):
        raise DatasetError("folder exists, is not empty and is not an rsdata dataset", dataset)
    try:
        dataset.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DatasetError(f"cannot create the dataset folder: {exc.strerror}", dataset) from exc


def open_or_create(dataset: Path) -> Manifest:
    """The dataset's manifest; an empty dataset is created if there is none (call under the lock)."""
    if (dataset / layout.MANIFEST).exists():
        return read_manifest(dataset)
    manifest = Manifest()
    layout.episodes_root(dataset).mkdir(exist_ok=True)
    write_manifest(dataset, manifest)
    return manifest


def make_temp_dir(dataset: Path, episode: str) -> Path:
    """Create ``episodes/.tmp-<episode>-<token>/`` holding rsdata's marker: where a writer builds a new revision."""
    if not layout.is_episode_id(episode):
        raise DatasetError(f"{episode!r} is not an episode id", dataset)
    root = layout.episodes_root(dataset)
    if root.is_symlink():
        raise UnsafeDatasetError("episodes is a symbolic link; rsdata never makes one: refusing an unsafe dataset", dataset)
    root.mkdir(exist_ok=True)
    tmp = root / layout.temp_dir_name(episode, uuid.uuid4().hex[: layout.TOKEN_LENGTH])
    tmp.mkdir()
    _mark(tmp, episode)
    return tmp


def _marker_text(episode: str) -> bytes:
    return f"made by rsdata for episode {episode}; deletable once the manifest does not list this folder\n".encode()


def _mark(folder: Path, episode: str) -> None:
    """Write the marker into ``folder`` (a stale marker or a link of that name is replaced, never followed)."""
    marker = folder / layout.MADE_MARKER
    marker.unlink(missing_ok=True)
    fd = os.open(marker, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    with os.fdopen(fd, "wb") as handle:
        handle.write(_marker_text(episode))


def _is_marked(folder: Path, episode: str) -> bool:
    """Whether ``folder`` is a real folder holding rsdata's marker for ``episode`` (links are never followed)."""
    marker = folder / layout.MADE_MARKER
    if folder.is_symlink() or not folder.is_dir() or marker.is_symlink() or not marker.is_file():
        return False
    want = _marker_text(episode)
    try:
        with marker.open("rb") as handle:
            return handle.read(len(want) + 1) == want
    except OSError:
        return False


def _own_episode(name: str) -> str | None:
    """The episode of a folder named exactly like one rsdata makes (a temp folder or a revision), else ``None``."""
    revision = layout.revision_dir_episode(name)
    return layout.temp_dir_episode(name) or (revision[0] if revision else None)


def made_by_rsdata(folder: Path) -> bool:
    """Whether ``folder`` (in ``episodes/``) is one rsdata made and may delete once unlisted: its name and marker say so."""
    episode = _own_episode(folder.name)
    return episode is not None and _is_marked(folder, episode)


def _warn(message: str) -> str:
    log.warning(message)
    return message


def collect_garbage(dataset: Path, manifest: Manifest) -> list[str]:
    """Remove the folders of interrupted writes that rsdata made; return a warning for anything else left.

    Removed: real folders directly in ``episodes/``, named exactly ``.tmp-<id>-<token>`` or
    ``<id>.r<N>``, not listed in the manifest, holding rsdata's marker. Nothing is
    followed through a symlink; a folder rsdata did not make is reported, never removed.
    """
    root = layout.episodes_root(dataset)
    if root.is_symlink():
        return [_warn(f"{root}: a symbolic link, not rsdata's folder: nothing collected")]
    if not root.is_dir():
        return []
    listed = {Path(e.dir).name for e in manifest.episodes}
    warnings = []
    for child in sorted(root.iterdir()):
        if child.name in listed:
            marker = child / layout.MADE_MARKER
            if not child.is_symlink() and (marker.is_symlink() or marker.is_file()):
                marker.unlink()  # the commit that listed it was interrupted before dropping the marker
            continue
        if made_by_rsdata(child):
            if problem := _remove(child):
                warnings.append(problem)
        else:
            what = "a symbolic link" if child.is_symlink() else "a folder" if child.is_dir() else "a file"
            warnings.append(_warn(f"{child}: {what} not listed in the manifest that rsdata did not make: left in place"))
    return warnings


def folder_files(folder: Path, known: Mapping[str, str] | None = None) -> dict[str, FileEntry]:
    """Size and sha256 of each file of a finished episode folder, after an fsync.

    ``known`` maps names to digests their writer computed while writing them (the
    episode MCAP), so those files are not read back to hash them.
    """
    files = {}
    for f in sorted(folder.iterdir()):
        if f.name == layout.MADE_MARKER:
            continue
        with f.open("rb") as handle:
            os.fsync(handle.fileno())
        digest = (known or {}).get(f.name) or sha256_file(f)
        files[f.name] = FileEntry(bytes=f.stat().st_size, sha256=digest)
    return files


def carry_files(entry: EpisodeEntry, source: Path, tmp: Path, replaced: set[str]) -> None:
    """Copy every file of a committed episode into its next revision, except those being rewritten.

    A new revision must keep what other stages added (joints, labels, features). Names are
    plain file names and a listed file that is a link must stay inside the dataset
    (checked when the manifest is read; checked again here).
    """
    for name in entry.files:
        if name in replaced:
            continue
        if not layout.is_plain_name(name):
            raise UnsafeDatasetError(f"{name!r} is not a plain file name: refusing to copy it", source)
        src, dst = source / name, tmp / name
        if src.is_symlink() and source.resolve().parents[1] not in src.resolve().parents:
            raise UnsafeDatasetError(f"{name} is a link to {src.resolve()}, outside the dataset: refusing to copy it", source)
        if dst.is_symlink():
            dst.unlink()
        shutil.copy2(src, dst)


def commit_revision(dataset: Path, manifest: Manifest, tmp: Path, entry: EpisodeEntry) -> EpisodeEntry:
    """Rename a finished folder into place as the episode's next revision and list it.

    The manifest is replaced atomically after the rename; the superseded revision
    is deleted only afterwards, so a crash at any point leaves a readable dataset
    (and folders :func:`collect_garbage` recognises as rsdata's). Only the
    superseded revision the manifest listed is deleted, and only if it is the
    real folder rsdata named for it.
    """
    root = layout.episodes_root(dataset)
    if not layout.is_episode_id(entry.id):
        raise DatasetError(f"{entry.id!r} is not an episode id", dataset)
    if tmp.parent != root or tmp.is_symlink() or not tmp.is_dir():
        raise DatasetError(f"not a folder of {root} rsdata is writing", tmp)
    old = manifest.get(entry.id)
    revision = (old.revision + 1) if old else 1
    final = root / layout.episode_dir_name(entry.id, revision)
    if final.is_symlink() or final.exists():
        if not _is_marked(final, entry.id):
            raise DatasetError(f"{final.name} is in the way of the episode's next revision, is not listed in the manifest "
                               "and rsdata did not make it: move it out of episodes/", final)
        shutil.rmtree(final)  # an interrupted commit of ours that never got listed
    _mark(tmp, entry.id)  # until listed, the folder is a removable leftover
    step("temp-written")
    fsync_dir(tmp)
    step("temp-fsynced")
    os.replace(tmp, final)
    fsync_dir(root)  # the rename is on disk before the manifest names it
    step("renamed")
    superseded = _retire(dataset, old) if old is not None else None
    entry = replace(entry, dir=f"{layout.EPISODES}/{final.name}", revision=revision)
    manifest.put(entry)
    write_manifest(dataset, manifest)
    step("manifest-replaced")
    (final / layout.MADE_MARKER).unlink(missing_ok=True)
    if superseded is not None:
        _remove(superseded)
    step("old-deleted")
    return entry


def _remove(folder: Path) -> str | None:
    """Delete one of rsdata's own folders (``rmtree`` unlinks links inside, never follows them); a warning if it fails."""
    try:
        shutil.rmtree(folder)
    except OSError as exc:
        return _warn(f"{folder}: cannot remove: {exc.strerror or exc}")
    return None


def _retire(dataset: Path, old: EpisodeEntry) -> Path | None:
    """Mark the revision about to be superseded as removable; ``None`` (and a warning) if it is not rsdata's folder."""
    folder = layout.episodes_root(dataset) / layout.episode_dir_name(old.id, old.revision)
    if old.dir != f"{layout.EPISODES}/{folder.name}":
        _warn(f"{dataset / old.dir}: the superseded revision is not the folder rsdata names for it: left in place")
        return None
    if folder.is_symlink() or not folder.is_dir():
        if folder.is_symlink():
            _warn(f"{folder}: the superseded revision is a symbolic link: left in place")
        return None
    _mark(folder, old.id)
    return folder
