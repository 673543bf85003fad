"""``rsdata demo``: generate the built-in sample, ingest it, attach the arm log, report.

The sample is what a user of RS-RGBD records: a D435i bag in librealsense's
ROS1 layout (with a dropped frame and IMU), a ROS2 ``.db3`` recording as current
librealsense writes it, a short video, an RS-RGBD frame folder with its
``semantics/`` labels, and the WAM joint log of the bag's take, attached to it.
Sample files already present are reused, so a second run skips every source.
Later stages (validation, splits, training) extend the demo.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rsdata.attach import attach_joints
from rsdata.info import dataset_info
from rsdata.ingest import IngestReport, ingest
from rsdata.samples.frame_folder import write_frame_folder
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag
from rsdata.samples.realsense_db3 import write_realsense_db3
from rsdata.samples.video import write_video
from rsdata.samples.wam_log import write_wam_json

BAG = "wam_pour_water_plasticbottle1_centricmug1.bag"
WAM_LOG = "wam_pour_water_plasticbottle1_centricmug1_wam.json"
FRAMES = 45


def _once(path: Path, write: Callable[[Path], Any]) -> Path:
    if not path.exists():
        write(path)
    return path


def write_sample(root: Path, frames: int = FRAMES) -> tuple[list[Path], Path]:
    """Write the demo's sources under ``root``; return the camera sources and the arm log."""
    root.mkdir(parents=True, exist_ok=True)
    sources = [
        _once(root / BAG, lambda p: write_realsense_bag(p, BagSpec(frames=frames, drop=(17,), imu=True))),
        _once(root / "human_hold_plastic_bottle.db3", lambda p: write_realsense_db3(p, frames=15, width=320, height=240)),
        _once(root / "human_grasp_cereal_box.mp4", lambda p: write_video(p, frames=frames)),
    ]
    video_folder = root / "frames" / "wam_grasp_pour" / "wam_water_plasticbottle1_glasscup3"
    if not video_folder.exists():
        video_folder = write_frame_folder(root / "frames", frames=12, width=320, height=240)
    sources.append(video_folder)
    log = _once(root / WAM_LOG, lambda p: write_wam_json(p, n=frames * 250 // 30))
    return sources, log


def run_demo(workdir: Path, workers: int = 2) -> tuple[IngestReport, str | None, dict[str, Any]]:
    """Generate the sample in ``workdir/sample``, ingest into ``workdir/dataset``; return report, attach note, info."""
    sources, log = write_sample(workdir / "sample")
    dataset = workdir / "dataset"
    report = ingest(sources, dataset, workers=workers)
    episode = Path(BAG).stem
    note = None
    bag_result = next((r for r in report.results if r.episode == episode), None)
    if bag_result is not None and bag_result.status == "ingested":
        note = attach_joints(dataset, episode, log)
    return report, note, dataset_info(dataset)
