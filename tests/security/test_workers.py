"""The worker processes of ``rsdata ingest --workers 2`` never outlive their parent.

SIGKILL of the parent: the kernel kills the workers (``PR_SET_PDEATHSIG``).
SIGTERM, or a ^C to the whole process group: the parent ends its pool, commits
every episode already written, says what it saved and exits 143 / 130; the
workers ignore ^C, so no worker traceback is printed. In every case a re-run
finishes the work. Processes are found through ``/proc`` (Linux only).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest

from rsdata.dataset import Dataset
from rsdata.format import commit
from rsdata.ingest import IngestInterrupted, ingest
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc to find processes")

DEADLINE_S = 30.0  # generous: the machine may be busy; the wait ends as soon as the condition holds


def stat(pid: int) -> tuple[str, int, str] | None:
    """(state, parent pid, start time) of a process, or None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1]), fields[19]


def children(parent: int) -> dict[int, str]:
    """Live children of ``parent``: pid -> start time."""
    out = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (info := stat(int(entry.name))) and info[1] == parent and info[0] != "Z":
            out[int(entry.name)] = info[2]
    return out


def alive(processes: dict[int, str]) -> dict[int, str]:
    """Those of ``processes`` still running (same pid and start time, not a zombie)."""
    return {pid: start for pid, start in processes.items() if (info := stat(pid)) and info[2] == start and info[0] != "Z"}


def wait_until(condition: Any, what: str) -> Any:
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        if value := condition():
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def sources(folder: Path, n: int = 4) -> list[Path]:
    """Bags big enough that each takes a worker a while to write."""
    return [write_realsense_bag(folder / f"take{i}.bag", BagSpec(frames=240, width=320, height=240, seed=i))
            for i in range(n)]


def start_ingest(bags: list[Path], out: Path, log: Path) -> subprocess.Popen[bytes]:
    """``rsdata ingest --workers 2`` in its own session (so a ^C can go to its whole process group)."""
    with log.open("wb") as handle:
        return subprocess.Popen([sys.executable, "-m", "rsdata", "ingest", *map(str, bags), "--out", str(out),
                                 "--workers", "2"], stdout=handle, stderr=subprocess.STDOUT, start_new_session=True)


def busy_workers(proc: subprocess.Popen[bytes], out: Path) -> dict[int, str]:
    """Once two workers run and one is writing an episode: every child of the ingest process."""
    def ready() -> dict[int, str] | None:
        assert proc.poll() is None, "ingest ended before it could be interrupted"
        kids = children(proc.pid)
        workers = [p for p in kids if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]
        root = out / "episodes"
        writing = root.is_dir() and any(p.name.startswith(".tmp-") for p in root.iterdir())
        return kids if len(workers) == 2 and writing else None

    return wait_until(ready, "two busy workers")


def committed(out: Path) -> int:
    """Episodes the manifest lists (0 before the first commit)."""
    try:
        return len(json.loads((out / "manifest.json").read_text())["episodes"])
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return 0


def assert_rerun_finishes(bags: list[Path], out: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "rsdata", "ingest", *map(str, bags), "--out", str(out),
                           "--workers", "2"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    ds = Dataset(out)
    assert sorted(ds.episode_ids) == sorted(b.stem for b in bags)
    assert ds.verify() == []
    assert not [p for p in (out / "episodes").iterdir() if p.name.startswith(".tmp-")]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return sources(tmp_path_factory.mktemp("worker-sources"))


@pytest.mark.slow
def test_sigkill_of_the_parent_leaves_no_worker(bags: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "ds"
    proc = start_ingest(bags, out, tmp_path / "log.txt")
    kids = busy_workers(proc, out)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    wait_until(lambda: not alive(kids), f"the workers {sorted(alive(kids))} to die with their parent")
    assert_rerun_finishes(bags, out)


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "group"), [(signal.SIGTERM, False), (signal.SIGINT, True)], ids=["SIGTERM", "^C"])
def test_sigterm_or_ctrl_c_ends_the_workers_and_says_what_was_saved(
    bags: list[Path], tmp_path: Path, signum: int, group: bool
) -> None:
    out = tmp_path / "ds"
    log = tmp_path / "log.txt"
    proc = start_ingest(bags, out, log)
    kids = busy_workers(proc, out)
    if group:  # ^C after the first commit, as a user sees an episode land; it goes to the whole foreground group
        wait_until(lambda: committed(out) >= 1, "the first commit")
        kids = children(proc.pid) | kids
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    assert proc.wait(timeout=120) == 128 + signum
    wait_until(lambda: not alive(kids), f"the workers {sorted(alive(kids))} to end")
    text = log.read_text()
    assert "Traceback" not in text, text
    saved = Dataset(out).episode_ids if (out / "manifest.json").exists() else []
    assert f"interrupted by {signal.Signals(signum).name}: {len(saved)} episode(s) committed" in text, text
    for episode in saved:
        assert episode in text
    line = next(line for line in text.splitlines() if line.startswith("interrupted by"))
    assert f", {len(bags) - len(saved)} source(s) left" in line
    printed = shlex.split(line.split("finish with: ", 1)[1])  # the command it prints, run as printed
    assert printed[:2] == ["rsdata", "ingest"]
    done = subprocess.run([sys.executable, "-m", "rsdata", *printed[1:]], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert sorted(Dataset(out).episode_ids) == sorted(b.stem for b in bags) and Dataset(out).verify() == []


@pytest.mark.slow
def test_episodes_written_before_a_signal_are_committed_not_left_in_temp_folders(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A signal during the first commit: the episode another worker finished meanwhile is still committed."""
    small = [write_realsense_bag(tmp_path / f"small{i}.bag", BagSpec(frames=4, width=64, height=48, seed=i))
             for i in range(2)]
    big = write_realsense_bag(tmp_path / "big.bag", BagSpec(frames=300, width=320, height=240, seed=9))
    finished: list[dict[str, Any]] = []
    both_small_done = threading.Event()
    real_set_result = Future.set_result

    def set_result(self: Future[Any], result: Any) -> None:  # the pool hands a written episode to the parent
        if isinstance(result, dict) and "tmp" in result:
            finished.append(result)
            if sum("small" in r["tmp"] for r in finished) == 2:
                both_small_done.set()
        real_set_result(self, result)

    signalled: list[bool] = []

    def at_step(name: str) -> None:
        if name == "renamed" and not signalled:  # the first commit, however soon the second small episode is written
            signalled.append(True)
            assert both_small_done.wait(DEADLINE_S * 4), "the second small episode was never written"
            os.kill(os.getpid(), signal.SIGINT)  # ^C while the first episode commits

    monkeypatch.setattr(Future, "set_result", set_result)
    monkeypatch.setattr(commit, "step_hooks", [at_step])
    with pytest.raises(IngestInterrupted) as stopped:
        ingest([small[0], big, small[1]], tmp_path / "ds", workers=2)
    assert stopped.value.signum == signal.SIGINT
    saved = [r.episode or "" for r in stopped.value.report.results if r.status == "ingested"]
    assert sorted(saved) == ["small0", "small1"]
    assert sorted(Dataset(tmp_path / "ds").episode_ids) == ["small0", "small1"]
    left = [p.name for p in (tmp_path / "ds" / "episodes").iterdir() if p.name.startswith(".tmp-")]
    assert all(name.startswith(".tmp-big-") for name in left), left
    assert multiprocessing.active_children() == []
