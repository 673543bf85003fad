"""`rsdata splits --check --stored` checks what ClipDataset will read, not a fresh computation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rsdata.ingest import ingest
from rsdata.samples.frame_folder import write_frame_folder


def rsdata(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rsdata", *args], capture_output=True, text=True, timeout=120)


def test_a_hand_edited_leak_in_the_stored_splits_is_caught(tmp_path: Path) -> None:
    for video in ("wam_water_plasticbottle1_glasscup3", "human_water_plasticbottle1_centricmug1"):
        write_frame_folder(tmp_path / "src", task=f"{video.split('_')[0]}_grasp_pour", video=video, frames=6,
                           width=32, height=24)
    ingest([tmp_path / "src"], tmp_path / "ds")
    assert rsdata("splits", "all", str(tmp_path / "ds"), "--check").returncode == 0
    assert rsdata("splits", "all", str(tmp_path / "ds"), "--check", "--stored").returncode == 0
    manifest = tmp_path / "ds" / "manifest.json"
    data = json.loads(manifest.read_text())
    data["splits"]["unknown"]["episodes"].append(data["splits"]["train"]["episodes"][0])
    manifest.write_text(json.dumps(data))
    done = rsdata("splits", "all", str(tmp_path / "ds"), "--check", "--stored")
    assert done.returncode == 1 and "split-overlap" in done.stdout
    assert json.loads(manifest.read_text()) == data  # --stored never writes
