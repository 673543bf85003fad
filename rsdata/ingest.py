"""``rsdata ingest``: turn sources into committed episodes of a dataset.

Each source becomes one episode, written into a temporary folder and committed
by a rename plus an atomic manifest update, so an interrupted ingest never
leaves a half episode that looks complete. Unchanged sources are skipped;
changed ones get a new episode revision. A failing source is reported and the
others still land.
"""

from __future__ import annotations

import ctypes
import os
import queue
import shutil
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Container, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rsdata.converters import registry
from rsdata.converters.joint_times import TimeOptions
from rsdata.converters.source import check_source, hold
from rsdata.errors import DatasetError, RsdataError
from rsdata.format import layout
from rsdata.format.commit import (
    collect_garbage,
    commit_revision,
    dataset_lock,
    folder_files,
    make_temp_dir,
    open_or_create,
    prepare_folder,
    step,
)
from rsdata.format.episode_writer import EpisodeWriter, WriteOptions
from rsdata.format.manifest import (
    EpisodeEntry,
    FileEntry,
    Manifest,
    read_manifest,
    sha256_file,
    source_fingerprint,
    source_sha256,
)

Progress = Callable[[str, int], None]  # (episode, frames just written)
ENGINES = ("local", "ray")  # where sources are converted: this machine's processes, or Ray tasks (rsdata.ingest_ray)


@dataclass(frozen=True)
class SourceResult:
    """What happened to one source."""

    source: str
    episode: str | None
    status: str  # "ingested" | "skipped" | "failed"
    message: str = ""
    frames: int = 0
    samples: int = 0  # joint and IMU samples
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()


@dataclass
class IngestReport:
    """Results of one ingest run, in source order."""

    dataset: str
    results: list[SourceResult] = field(default_factory=list)
    passed_over: list[tuple[str, str]] = field(default_factory=list)  # (file, reason) of searched folders
    sources: int = 0  # sources found; after an interrupt, those without a result are the ones left

    @property
    def left(self) -> int:
        """Sources with no result yet (an interrupted run's unfinished ones)."""
        return max(0, self.sources - len(self.results))

    @property
    def failed(self) -> list[SourceResult]:
        """Sources that did not land."""
        return [r for r in self.results if r.status == "failed"]


def expand_sources(paths: Sequence[Path], passed_over: list[tuple[str, str]] | None = None) -> list[Path]:
    """Resolve the user's paths to one path per episode source (folders are searched).

    Each file of a searched folder that is neither a source nor part of one (a frame
    folder's images, a LeRobot dataset's files, the labels beside a source) is added to
    ``passed_over`` as (file, reason): a folder ingest never skips a file silently.
    """
    from rsdata.converters import frame_folder

    out: list[Path] = []
    for path in paths:
        if not path.exists():
            out.append(path)  # reported as a failed source, not a crash
            continue
        if path.is_dir():
            try:
                out.extend(registry.members(path))  # a LeRobot dataset: one member path per episode
                continue
            except RsdataError:
                pass
            videos = frame_folder.find_videos(path)
            held = registry.collections_under(path)  # LeRobot datasets inside: their files are not sources
            files = [p for p in sorted(path.rglob("*")) if p.is_file() and not any(h in p.parents for h in held)
                     and not any(v in p.parents for v in videos)]
            reasons = {p: _not_recognised(p) for p in files}
            found = [m for h in held for m in registry.members(h)] + videos + [p for p in files if reasons[p] is None]
            beside = {d for d in (labels_beside(f) for f in found) if d is not None}
            if passed_over is not None:
                passed_over.extend((str(p), why) for p, why in reasons.items()
                                   if why is not None and not any(d in p.parents for d in beside))
            out.extend(found or [path])
        else:
            out.append(path)
    unique: dict[Path, Path] = {}
    for path in out:  # the same source named twice (or found twice) is one episode
        unique.setdefault(path.resolve(), path)
    return list(unique.values())


def _not_recognised(path: Path) -> str | None:
    """Why no converter takes ``path`` (``None``: one does)."""
    try:
        registry.converter_for(path)
        return None
    except RsdataError as exc:
        return exc.message


def _base_name(path: Path) -> str:
    return layout.sanitize_episode_id(path.stem if path.is_file() else path.name)


def _clashing(paths: Sequence[Path]) -> set[str]:
    """Names that several of ``paths`` share: those episodes are named with their parent folder too."""
    counts = Counter(_base_name(p) for p in paths)
    return {name for name, n in counts.items() if n > 1}


def _episode_id(path: Path, manifest: Manifest, taken: set[str], clashing: Container[str] = frozenset()) -> str:
    """Id from the source name; the same source keeps its id. Sources that share a name are told apart by
    their parent folder (``cam_left/episode_000000.mp4`` → ``cam_left_episode_000000``); a clash left
    after that gets a ``-2`` suffix."""
    resolved = str(path.resolve())
    for entry in manifest.episodes:
        if entry.source == resolved:
            return entry.id
    base = _base_name(path)
    if base in clashing and path.parent.name:
        base = layout.sanitize_episode_id(f"{path.parent.name}_{base}")
    candidate, n = base, 2
    while candidate in taken or (manifest.get(candidate) is not None):
        candidate, n = f"{base}-{n}", n + 1
    return candidate


SEMANTICS = "semantics"


def labels_beside(source: Path, notes: list[str] | None = None) -> Path | None:
    """The ``semantics/`` folder beside a source's data, the one rule for every kind (docs/format.md, Labels).

    A folder named ``semantics`` next to the recording: beside a bag, ``.db3``, video
    or joint log file (``<task>/<video>/take.bag`` → ``<task>/<video>/semantics/``),
    as the RS-RGBD release has it beside a video's frames folder
    (``<task>/<video>/<video>/`` → ``<task>/<video>/semantics/``, which the frame-folder
    converter reports itself). Its files name no episode, so it belongs to one source:
    when other sources of the same type (suffix) share the folder it is not applied,
    and a note in ``notes`` says so.
    """
    folder = source.parent / SEMANTICS
    if not folder.is_dir() or source.name == SEMANTICS:
        return None
    kind = source.suffix.lower()
    others = [p.name for p in source.parent.iterdir()
              if p.name not in (source.name, SEMANTICS) and p.suffix.lower() == kind and p.is_dir() == source.is_dir()]
    if others:
        if notes is not None:
            notes.append(f"labels in {folder} not applied: {len(others) + 1} sources share that folder "
                         f"({source.name}, {others[0]}{', …' if len(others) > 1 else ''}); give each recording its own "
                         "folder, or attach them with `rsdata annotate DATASET LABELS --episode ID`")
        return None
    return folder


def _write_one(
    source: str, episode: str, dataset: str, options: WriteOptions, kind: str | None, profile: str | None,
    reading: TimeOptions | None, ticks: Any
) -> dict[str, Any]:
    """Worker: convert one source into a temporary episode folder; return its details."""
    path = Path(source)
    started = time.perf_counter()
    with hold(path) as held:  # a file is opened once: detection, the reading and the hash share it
        recording = registry.open_recording(path, kind=kind, profile=profile, time=reading)
        recording.episode = episode
        if recording.annotations_dir is None and recording.kind != "frame_folder" and registry.container(path) == path:
            recording.annotations_dir = labels_beside(path, recording.warnings)
        tmp = make_temp_dir(Path(dataset), episode)
        try:
            writer = EpisodeWriter(recording, tmp, options)
            row = writer.write(progress=(lambda n: ticks.put((episode, n))) if ticks else None)
            files = folder_files(tmp, writer.digests)  # the MCAP was hashed while it was written
            # hashed while it was read (the rest now); a folder's files are hashed on their own
            digest = held.sha256() if held is not None else source_sha256(registry.container(path))
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return {
        "tmp": str(tmp),
        "files": files,
        "frames": int(row["color_frames"] + row["depth_frames"]),
        "kind": recording.kind,
        "sha256": digest,
        "samples": int(row["joint_samples"] + row["imu_samples"]),
        "warnings": list(recording.warnings),
        "annotations_dir": row["annotations_dir"],
        "labels": list(recording.labels),
        "seconds": time.perf_counter() - started,
    }


def _commit(
    dataset: Path, manifest: Manifest, episode: str, path: Path, done: dict[str, Any], options: WriteOptions,
    extra: dict[str, Any], rewritten: set[str],
) -> None:
    """List a freshly ingested episode folder (with its joints and labels) in the manifest: one commit."""
    tmp = Path(done["tmp"])
    files = dict(done["files"])
    for name in rewritten:  # only the files completing the episode changed since the worker hashed them
        files[name] = _file_entry(tmp / name)
    size, mtime = source_fingerprint(registry.container(path))
    entry = EpisodeEntry(
        id=episode,
        dir="",
        revision=0,
        source=str(path.resolve()),
        source_kind=done["kind"],
        source_size=size,
        source_mtime_ns=mtime,
        source_sha256=done["sha256"],
        options=options.as_dict() | extra,
        files=files,
    )
    commit_revision(dataset, manifest, tmp, entry)


def _file_entry(path: Path) -> FileEntry:
    with path.open("rb") as handle:
        os.fsync(handle.fileno())
    return FileEntry(bytes=path.stat().st_size, sha256=sha256_file(path))


def _staged(dataset: Path, episode: str, tmp: Path, manifest: Manifest) -> Any:
    """The episode being written in ``tmp``, opened for reading like a committed one (its tables hashed as read)."""
    from rsdata.dataset import Dataset, Episode

    files = {
        f.name: FileEntry(bytes=f.stat().st_size, sha256=sha256_file(f) if f.suffix == ".parquet" else "")
        for f in tmp.iterdir()
        if f.is_file()
    }
    entry = EpisodeEntry(episode, f"{layout.EPISODES}/{tmp.name}", 0, "", "", 0, 0, "", {}, files)
    return Episode(Dataset(dataset, manifest), entry)


Completion = tuple[dict[str, Any], set[str], list[str]]  # extra manifest options, rewritten files, notes


def _complete(dataset: Path, episode: str, tmp: Path, done: dict[str, Any], manifest: Manifest) -> Completion:
    """Finish a written episode in its temporary folder, before its one commit (the lock is held).

    The joint log attached to the previous revision and the previous labels come
    from the copies kept in the dataset: a path a manifest records is never opened
    again. The labels folder found beside the source being ingested is read now.
    An episode and its labels are committed together, so a crash keeps both or
    neither, and the previous revision (with its labels) stays until the commit.
    """
    from rsdata.dataset import Dataset, Episode

    previous = manifest.get(episode)
    old = Episode(Dataset(dataset, manifest), previous) if previous is not None else None
    extra, rewritten, notes = _reattach(dataset, episode, tmp, old, manifest) if old is not None else ({}, set(), [])
    step("joints-applied")
    labels = _label(dataset, episode, tmp, manifest, done["annotations_dir"], old, done.get("labels", ()))
    step("labels-applied")
    return extra | labels[0], rewritten | labels[1], notes + labels[2]


def _reattach(dataset: Path, episode: str, tmp: Path, old: Any, manifest: Manifest) -> Completion:
    """Attach again, from the dataset's copy, the joint log the previous revision had."""
    from rsdata.converters.joint_attach import ATTACHED, stored_joints, write_joints

    record = old.entry.options.get(ATTACHED)
    if not isinstance(record, dict):
        return {}, set(), []
    joints = stored_joints(old)
    if joints is None or len(joints) == 0:
        return {}, set(), ["the previous revision holds no copy of its attached joint log: attach it again"]
    name = Path(str(record.get("source", "joint log")))  # a name for messages only: never opened
    try:
        shift, summary = write_joints(_staged(dataset, episode, tmp, manifest), tmp, joints, name, [])
    except RsdataError as exc:
        return {}, set(), [f"the joint log attached before could not be attached again: {exc}"]
    rewritten = {layout.MCAP, layout.TABLE_FILES["joints"], layout.TABLE_FILES["episode"]}
    return {ATTACHED: record | shift}, rewritten, ["re-" + summary + " (from the copy kept in the dataset)"]


def _label(
    dataset: Path, episode: str, tmp: Path, manifest: Manifest, annotations_dir: str | None, old: Any,
    own: Sequence[Any] = (),
) -> Completion:
    """Give the new revision the previous revision's labels, updated from the labels folder beside the source.

    Records that could not be used are reported by file and line (never their
    text), not fatal. Previous labels that cannot be carried over fail the
    source: the previous revision is kept rather than losing them.
    """
    from rsdata.annotations.annotate import LABELS_OPTION, carry_labels, record_label_sources, write_labels
    from rsdata.annotations.read import read_annotations
    from rsdata.annotations.records import Segment
    from rsdata.dataset.segments import segments_of

    previous = segments_of(old) if old is not None else []
    folder = Path(annotations_dir).resolve() if annotations_dir else None
    fresh, notes = [], []
    if folder is not None:
        try:
            parsed = read_annotations(folder, episode=episode)
        except RsdataError as exc:
            notes.append(f"labels beside the source not read: {exc}")
            folder = None
        else:
            fresh = [s for s in parsed.segments if layout.sanitize_episode_id(s.episode) == episode]
            notes += [f"label finding: {_where(f.file, f.line)}: {f.severity} [{f.check}]" for f in parsed.findings]
    if own and folder is None:  # labels the source carries (LeRobot tasks): they replace those read from it before
        folder = Path(own[0].source).parent
        fresh = [Segment(o.start, o.end, o.type, o.text, (o.text,), o.source, o.line, episode) for o in own]
    segments = [replace(s, episode=episode) for s in carry_labels(previous, folder, fresh)]
    if not segments:
        return {}, set(), notes
    try:
        result = write_labels(_staged(dataset, episode, tmp, manifest), tmp, segments)
    except RsdataError as exc:
        if previous:
            raise DatasetError(
                f"episode {episode}: its labels cannot be carried into the new revision ({exc}); "
                "the previous revision is kept", dataset) from exc
        return {}, set(), [f"labels not applied: {exc}", *notes]
    taken_fresh = sum(1 for s in segments if s.source in {f.source for f in fresh})
    where = ([f"the previous revision ({len(segments) - taken_fresh} segments)"] if len(segments) > taken_fresh else [])
    where += [folder.name] if folder is not None and taken_fresh else []
    recorded = list(old.entry.options.get(LABELS_OPTION, [])) if old is not None else []
    options = record_label_sources({LABELS_OPTION: recorded}, [folder] if folder is not None and taken_fresh else [])
    rewritten = {layout.MCAP, layout.TABLE_FILES["frames"], layout.TABLE_FILES["segments"]}
    note = f"labelled {result.labelled_frames} of {result.frames} frames from {' and '.join(where)}"
    return options, rewritten, [note, *notes]


def _where(file: str | None, line: int | None) -> str:
    return (file or "<labels>") + (f":{line}" if line else "")


def _unchanged(entry: EpisodeEntry | None, path: Path, options: WriteOptions) -> bool:
    wanted = options.as_dict()
    if entry is None or {k: entry.options.get(k) for k in wanted} != wanted:
        return False
    if (entry.source_size, entry.source_mtime_ns) == source_fingerprint(path):
        return True
    return bool(entry.source_sha256) and entry.source_sha256 == source_sha256(path)


class IngestInterrupted(KeyboardInterrupt):
    """Ingest stopped by SIGINT or SIGTERM; ``report`` lists what was committed before it stopped."""

    def __init__(self, report: IngestReport, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.report = report
        self.signum = signum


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
    time_unit: str | None = None,
    time_repair: str = "reject",
    engine: str = "local",
    address: str | None = None,
) -> IngestReport:
    """Ingest ``sources`` into the dataset at ``out``; see the module docstring.

    SIGINT or SIGTERM stops it cleanly: the workers are ended, every episode
    already written is committed, and :class:`IngestInterrupted` carries the report.
    ``time_unit`` (s, ms, us, ns) and ``time_repair`` (reject, sort, drop) say how
    joint-log times are read (see :mod:`rsdata.converters.joint_times`).
    ``engine="ray"`` converts each source as a task on the Ray cluster at ``address``
    (``auto``, ``HOST:PORT``; none: a local Ray) and commits here (:mod:`rsdata.ingest_ray`).
    """
    if engine not in ENGINES:
        raise DatasetError(f"unknown ingest engine {engine!r} (known: {', '.join(ENGINES)})", out)
    reading = TimeOptions(time_unit, time_repair)
    options = replace(options or WriteOptions(), workers=max(1, workers))
    out = Path(out)
    report = IngestReport(dataset=str(out))
    prepare_folder(out)
    with _Signals() as stop, dataset_lock(out):
        try:
            manifest = open_or_create(out)
            collect_garbage(out, manifest)
            jobs: list[tuple[Path, str]] = []
            taken: set[str] = set()
            expanded = expand_sources(list(sources), report.passed_over)
            clashing = _clashing(expanded)
            report.sources = len(expanded)
            for path in expanded:
                if not registry.container(path).exists():
                    report.results.append(SourceResult(str(path), None, "failed", f"{path}: no such file or folder"))
                    continue
                try:
                    check_source(path)  # a device or FIFO is refused before anything reads or hashes it
                except RsdataError as exc:
                    report.results.append(SourceResult(str(path), None, "failed", str(exc)))
                    continue
                episode = _episode_id(path, manifest, taken, clashing)
                taken.add(episode)
                if not force and _unchanged(manifest.get(episode), registry.container(path), options):
                    report.results.append(SourceResult(str(path), episode, "skipped", "unchanged"))
                    continue
                jobs.append((path, episode))
            if engine == "ray":
                from rsdata import ingest_ray

                runs = ingest_ray.run(jobs, out, options, kind, profile, reading, _write_one, address, debug, stop, progress)
            else:
                runs = _run(jobs, out, options, workers, kind, profile, reading, progress, debug, stop)
            for path, episode, outcome in runs:
                with stop.deferred():  # a commit is never cut short by a signal
                    manifest = _land(out, manifest, path, episode, outcome, options, report)
            if stop.signum is not None:  # it came during the last commit
                raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise IngestInterrupted(report, stop.signum or signal.SIGINT) from exc
    return report


def _land(
    out: Path, manifest: Manifest, path: Path, episode: str, outcome: Any, options: WriteOptions, report: IngestReport
) -> Manifest:
    """Complete and commit one written episode (or report its failure); return the manifest after it."""
    if isinstance(outcome, BaseException):
        message = str(outcome) if isinstance(outcome, RsdataError) else f"{path}: {type(outcome).__name__}: {outcome}"
        report.results.append(SourceResult(str(path), episode, "failed", message))
        return manifest
    tmp = Path(outcome["tmp"])
    try:
        step("episode-written")
        extra, rewritten, notes = _complete(out, episode, tmp, outcome, manifest)
        _commit(out, manifest, episode, path, outcome, options, extra, rewritten)
    except RsdataError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        report.results.append(SourceResult(str(path), episode, "failed", str(exc)))
        return read_manifest(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    report.results.append(
        SourceResult(
            str(path),
            episode,
            "ingested",
            frames=outcome["frames"],
            samples=outcome["samples"],
            seconds=outcome["seconds"],
            warnings=tuple(outcome["warnings"]) + tuple(notes),
        )
    )
    return manifest  # commit_revision listed the entry in it and wrote it; the lock is held: nothing else changed it


class _Signals:
    """SIGINT and SIGTERM during an ingest: raise ``KeyboardInterrupt`` where nothing is lost, else note it.

    Inside :meth:`deferred` (a commit, the worker pool's loop) a signal is only
    recorded in ``signum``; the pool loop polls it and winds down.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._interruptible = True
        self._saved: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._saved[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._saved.items():
            signal.signal(signum, handler)

    def _handle(self, signum: int, _frame: Any) -> None:
        self.signum = self.signum or signum
        if self._interruptible:
            raise KeyboardInterrupt

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """Record signals instead of raising them inside the block."""
        before, self._interruptible = self._interruptible, False
        try:
            yield
        finally:
            self._interruptible = before


def _run(
    jobs: list[tuple[Path, str]],
    out: Path,
    options: WriteOptions,
    workers: int,
    kind: str | None,
    profile: str | None,
    reading: TimeOptions | None,
    progress: Progress | None,
    debug: bool,
    stop: _Signals,
) -> Iterator[tuple[Path, str, Any]]:
    """Run the jobs in this process (one source) or in a process pool (several)."""
    if len(jobs) <= 1 or workers <= 1:
        for path, episode in jobs:
            if stop.signum is not None:
                raise KeyboardInterrupt
            ticks = _DirectTicks(progress) if progress else None
            try:
                yield path, episode, _write_one(str(path), episode, str(out), options, kind, profile, reading, ticks)
            except Exception as exc:  # reported per source; --debug re-raises
                if debug:
                    raise
                yield path, episode, exc
        return
    yield from _pool(jobs, out, replace(options, workers=1), min(workers, len(jobs)), kind, profile, reading, progress, debug, stop)


def _pool(
    jobs: list[tuple[Path, str]],
    out: Path,
    options: WriteOptions,
    workers: int,
    kind: str | None,
    profile: str | None,
    reading: TimeOptions | None,
    progress: Progress | None,
    debug: bool,
    stop: _Signals,
) -> Iterator[tuple[Path, str, Any]]:
    """Write the jobs in worker processes that die with this one; on a signal, end them and yield what finished."""
    ctx = get_context("spawn")
    ticks = ctx.Queue() if progress else None
    with stop.deferred():
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(), ticks))
        finished = False
        try:
            # Workers start with SIGINT and SIGTERM blocked (they inherit the mask) until they ignore SIGINT.
            blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
            try:
                sink = _WorkerTicks() if ticks is not None else None
                futures = {pool.submit(_write_one, str(p), e, str(out), options, kind, profile, reading, sink): (p, e) for p, e in jobs}
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
            pending: set[Future[Any]] = set(futures)
            while pending and stop.signum is None:
                done, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
                _drain(ticks, progress)
                for future in sorted(done, key=list(futures).index):
                    exc = future.exception()
                    if exc is not None and debug:
                        raise exc
                    yield *futures[future], exc if exc is not None else future.result()
            _drain(ticks, progress)
            if stop.signum is not None:
                _end_workers(pool)  # their episodes are unfinished; the next ingest removes the temp folders
                for future in pending:
                    if future.done() and not future.cancelled() and future.exception() is None:
                        yield *futures[future], future.result()
                raise KeyboardInterrupt
            finished = True
        finally:
            if not finished:
                _end_workers(pool)
            pool.shutdown(wait=True, cancel_futures=True)


def _end_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes now (Python 3.14 has ``terminate_workers``)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=10)
        if process.is_alive():
            process.kill()
    pool.shutdown(wait=True, cancel_futures=True)


_PR_SET_PDEATHSIG = 1
_TICKS: Any = None  # in a worker: the queue its progress goes to


def _worker_init(parent: int, ticks: Any) -> None:
    """Worker start: die with the parent, ignore ^C (the parent handles it), send progress to ``ticks``."""
    global _TICKS
    _TICKS = ticks
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    if not _die_with_parent():
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if os.getppid() != parent:  # the parent died before this worker asked to die with it
        os._exit(1)


def _die_with_parent() -> bool:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return bool(libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0)
    except (OSError, AttributeError):
        return False


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)


class _WorkerTicks:
    """Progress sink passed to a worker's job: puts go to the worker's queue."""

    def put(self, item: tuple[str, int]) -> None:
        if _TICKS is not None:
            _TICKS.put(item)


class _DirectTicks:
    """Progress sink used when the episode is written in this process."""

    def __init__(self, progress: Progress) -> None:
        self._progress = progress

    def put(self, item: tuple[str, int]) -> None:
        self._progress(*item)


def _drain(ticks: Any, progress: Progress | None) -> None:
    if ticks is None or progress is None:
        return
    while True:
        try:
            progress(*ticks.get_nowait())
        except queue.Empty:
            return
