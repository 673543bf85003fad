"""``rsdata ingest``: turn sources into committed episodes of a dataset.

Each source becomes one episode, written into a temporary folder and committed
by a rename plus an atomic manifest update, so an interrupted ingest never
leaves a half episode that looks complete. Unchanged sources are skipped;
changed ones get a new episode revision. A failing source is reported and the
others still land.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rsdata.converters import registry
from rsdata.errors import DatasetError, RsdataError
from rsdata.format import layout
from rsdata.format.episode_writer import EpisodeWriter, WriteOptions
from rsdata.format.manifest import EpisodeEntry, FileEntry, Manifest, read_manifest, sha256_file, write_manifest

Progress = Callable[[str, int], None]  # (episode, frames just written)


@dataclass(frozen=True)
class SourceResult:
    """What happened to one source."""

    source: str
    episode: str | None
    status: str  # "ingested" | "skipped" | "failed"
    message: str = ""
    frames: int = 0
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()


@dataclass
class IngestReport:
    """Results of one ingest run, in source order."""

    dataset: str
    results: list[SourceResult] = field(default_factory=list)

    @property
    def failed(self) -> list[SourceResult]:
        """Sources that did not land."""
        return [r for r in self.results if r.status == "failed"]


def expand_sources(paths: Sequence[Path]) -> list[Path]:
    """Resolve the user's paths to one path per episode source (folders are searched)."""
    from rsdata.converters import frame_folder

    out: list[Path] = []
    for path in paths:
        if not path.exists():
            out.append(path)  # reported as a failed source, not a crash
            continue
        if path.is_dir():
            try:
                registry.converter_for(path)
                out.append(path)
                continue
            except RsdataError:
                pass
            videos = frame_folder.find_videos(path)
            children = [p for p in sorted(path.rglob("*")) if p.is_file() and _recognised(p)]
            found = videos + [c for c in children if not any(v in c.parents for v in videos)]
            out.extend(found or [path])
        else:
            out.append(path)
    return out


def _recognised(path: Path) -> bool:
    try:
        registry.converter_for(path)
        return True
    except RsdataError:
        return False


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
    import hashlib

    digest = hashlib.sha256()
    for p in sorted(q for q in path.rglob("*") if q.is_file()):
        digest.update(str(p.relative_to(path)).encode() + b"\0" + sha256_file(p).encode())
    return digest.hexdigest()


@contextmanager
def dataset_lock(dataset: Path) -> Iterator[None]:
    """Hold the dataset's write lock; a second writer gets a clear error."""
    handle = (dataset / layout.LOCK).open("a")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise DatasetError("another rsdata process is writing this dataset", dataset) from None
    try:
        yield
    finally:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


def open_or_create(dataset: Path) -> Manifest:
    """The dataset's manifest; a new empty dataset is created in an empty or missing folder."""
    if (dataset / layout.MANIFEST).exists():
        return read_manifest(dataset)
    if dataset.exists() and any(p.name != layout.LOCK for p in dataset.iterdir()):
        raise DatasetError("folder exists, is not empty and is not an rsdata dataset", dataset)
    dataset.mkdir(parents=True, exist_ok=True)
    manifest = Manifest()
    layout.episodes_root(dataset).mkdir(exist_ok=True)
    write_manifest(dataset, manifest)
    return manifest


def collect_garbage(dataset: Path, manifest: Manifest) -> None:
    """Remove temporary folders and episode revisions the manifest no longer lists."""
    root = layout.episodes_root(dataset)
    keep = {e.dir for e in manifest.episodes}
    for child in root.iterdir() if root.exists() else ():
        rel = f"{layout.EPISODES}/{child.name}"
        if child.is_dir() and rel not in keep and (child.name.startswith(layout.TMP_PREFIX) or ".r" in child.name):
            shutil.rmtree(child, ignore_errors=True)


def _episode_id(path: Path, manifest: Manifest, taken: set[str]) -> str:
    """Id from the source name; the same source keeps its id, a clash gets a suffix."""
    resolved = str(path.resolve())
    for entry in manifest.episodes:
        if entry.source == resolved:
            return entry.id
    base = layout.sanitize_episode_id(path.stem if path.is_file() else path.name)
    candidate, n = base, 2
    while candidate in taken or (manifest.get(candidate) is not None):
        candidate, n = f"{base}-{n}", n + 1
    return candidate


def _write_one(
    source: str, episode: str, dataset: str, options: WriteOptions, kind: str | None, profile: str | None, ticks: Any
) -> dict[str, Any]:
    """Worker: convert one source into a temporary episode folder; return its details."""
    path = Path(source)
    started = time.perf_counter()
    recording = registry.open_recording(path, kind=kind, profile=profile)
    recording.episode = episode
    tmp = layout.episodes_root(Path(dataset)) / layout.temp_dir_name(episode, uuid.uuid4().hex[:8])
    try:
        row = EpisodeWriter(recording, tmp, options).write(progress=(lambda n: ticks.put((episode, n))) if ticks else None)
        files = folder_files(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {
        "tmp": str(tmp),
        "files": files,
        "frames": int(row["color_frames"] + row["depth_frames"]),
        "kind": recording.kind,
        "warnings": list(recording.warnings),
        "seconds": time.perf_counter() - started,
    }


def folder_files(folder: Path) -> dict[str, FileEntry]:
    """Size and sha256 of each file of a finished episode folder, after an fsync."""
    files = {}
    for f in sorted(folder.iterdir()):
        with f.open("rb") as handle:
            os.fsync(handle.fileno())
        files[f.name] = FileEntry(bytes=f.stat().st_size, sha256=sha256_file(f))
    return files


def commit_revision(dataset: Path, manifest: Manifest, tmp: Path, entry: EpisodeEntry) -> EpisodeEntry:
    """Rename a finished folder into place as the episode's next revision and list it.

    The manifest is replaced atomically after the rename; the superseded revision
    is deleted only afterwards, so a crash at any point leaves a readable dataset.
    """
    old = manifest.get(entry.id)
    revision = (old.revision + 1) if old else 1
    final = layout.episodes_root(dataset) / layout.episode_dir_name(entry.id, revision)
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    entry = replace(entry, dir=f"{layout.EPISODES}/{final.name}", revision=revision)
    manifest.put(entry)
    write_manifest(dataset, manifest)
    if old is not None and old.dir != entry.dir:
        shutil.rmtree(dataset / old.dir, ignore_errors=True)
    return entry


def _commit(dataset: Path, manifest: Manifest, episode: str, path: Path, done: dict[str, Any], options: WriteOptions) -> None:
    """List a freshly ingested episode folder in the manifest."""
    size, mtime = source_fingerprint(path)
    entry = EpisodeEntry(
        id=episode,
        dir="",
        revision=0,
        source=str(path.resolve()),
        source_kind=done["kind"],
        source_size=size,
        source_mtime_ns=mtime,
        source_sha256=done.get("sha256", ""),
        options=options.as_dict(),
        files=done["files"],
    )
    commit_revision(dataset, manifest, Path(done["tmp"]), entry)


def _unchanged(entry: EpisodeEntry | None, path: Path, options: WriteOptions) -> bool:
    if entry is None or entry.options != options.as_dict():
        return False
    if (entry.source_size, entry.source_mtime_ns) == source_fingerprint(path):
        return True
    return bool(entry.source_sha256) and entry.source_sha256 == source_sha256(path)


def ingest(
    sources: Sequence[Path],
    out: Path,
    options: WriteOptions | None = None,
    workers: int = 1,
    kind: str | None = None,
    profile: str | None = None,
    force: bool = False,
    progress: Progress | None = None,
    debug: bool = False,
) -> IngestReport:
    """Ingest ``sources`` into the dataset at ``out``; see the module docstring."""
    options = replace(options or WriteOptions(), workers=max(1, workers))
    out = Path(out)
    report = IngestReport(dataset=str(out))
    manifest = open_or_create(out)
    with dataset_lock(out):
        manifest = read_manifest(out)
        collect_garbage(out, manifest)
        jobs: list[tuple[Path, str]] = []
        taken: set[str] = set()
        for path in expand_sources(list(sources)):
            if not path.exists():
                report.results.append(SourceResult(str(path), None, "failed", f"{path}: no such file or folder"))
                continue
            episode = _episode_id(path, manifest, taken)
            taken.add(episode)
            if not force and _unchanged(manifest.get(episode), path, options):
                report.results.append(SourceResult(str(path), episode, "skipped", "unchanged"))
                continue
            jobs.append((path, episode))
        for path, episode, outcome in _run(jobs, out, options, workers, kind, profile, progress, debug):
            if isinstance(outcome, BaseException):
                message = str(outcome) if isinstance(outcome, RsdataError) else f"{path}: {type(outcome).__name__}: {outcome}"
                report.results.append(SourceResult(str(path), episode, "failed", message))
                continue
            outcome["sha256"] = source_sha256(path)
            _commit(out, manifest, episode, path, outcome, options)
            report.results.append(
                SourceResult(
                    str(path), episode, "ingested", "", outcome["frames"], outcome["seconds"], tuple(outcome["warnings"])
                )
            )
    return report


def _run(
    jobs: list[tuple[Path, str]],
    out: Path,
    options: WriteOptions,
    workers: int,
    kind: str | None,
    profile: str | None,
    progress: Progress | None,
    debug: bool,
) -> Iterator[tuple[Path, str, Any]]:
    """Run the jobs in this process (one source) or in a process pool (several)."""
    if len(jobs) <= 1 or workers <= 1:
        for path, episode in jobs:
            ticks = _DirectTicks(progress) if progress else None
            try:
                yield path, episode, _write_one(str(path), episode, str(out), options, kind, profile, ticks)
            except Exception as exc:  # reported per source; --debug re-raises
                if debug:
                    raise
                yield path, episode, exc
        return
    per_job = replace(options, workers=1)
    ctx = get_context("spawn")
    with ctx.Manager() as manager, ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
        ticks = manager.Queue() if progress else None
        futures = {
            pool.submit(_write_one, str(p), e, str(out), per_job, kind, profile, ticks): (p, e) for p, e in jobs
        }
        pending = set(futures)
        while pending:
            finished = [f for f in pending if f.done()]
            _drain(ticks, progress)
            if not finished:
                time.sleep(0.05)
                continue
            for future in finished:
                pending.discard(future)
                path, episode = futures[future]
                exc = future.exception()
                if exc is not None and debug:
                    raise exc
                yield path, episode, exc if exc is not None else future.result()
        _drain(ticks, progress)


class _DirectTicks:
    """Progress sink used when the episode is written in this process."""

    def __init__(self, progress: Progress) -> None:
        self._progress = progress

    def put(self, item: tuple[str, int]) -> None:
        self._progress(*item)


def _drain(ticks: Any, progress: Progress | None) -> None:
    if ticks is None or progress is None:
        return
    while not ticks.empty():
        progress(*ticks.get_nowait())
