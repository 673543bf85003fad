"""``rsdata demo``: generate the built-in sample, ingest it, and report what landed.

The sample is what a user of RS-RGBD records: a D435i bag in librealsense's
ROS1 layout (with a dropped frame and IMU), a ROS2 ``.db3`` recording as current
librealsense writes it, a short video, a WAM joint log and an RS-RGBD frame
folder with its ``semantics/`` labels. Later stages (validation,
splits, training) extend the demo.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rsdata.ingest import IngestReport, ingest
from rsdata.info import dataset_info
from rsdata.samples.frame_folder import write_frame_folder
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag
from rsdata.samples.realsense_db3 import write_realsense_db3
from rsdata.samples.video import write_video
from rsdata.samples.wam_log import write_wam_json


def write_sample(root: Path, frames: int = 45) -> list[Path]:
    """Write the demo's sources under ``root``; return them."""
    root.mkdir(parents=True, exist_ok=True)
    bag = write_realsense_bag(root / "wam_pour_water_plasticbottle1_centricmug1.bag", BagSpec(frames=frames, drop=(17,), imu=True))
    video = write_video(root / "human_grasp_cereal_box.mp4", frames=frames)
    wam = write_wam_json(root / "wam_trajectory.json", n=frames * 250 // 30)
    db3 = write_realsense_db3(root / "human_hold_plastic_bottle.db3", frames=15, width=320, height=240)
    folder = write_frame_folder(root / "frames", frames=12, width=320, height=240)
    return [bag, db3, video, wam, folder]


def run_demo(workdir: Path, workers: int = 2) -> tuple[IngestReport, dict[str, Any]]:
    """Generate the sample in ``workdir/sample``, ingest into ``workdir/dataset``, return report and info."""
    sources = write_sample(workdir / "sample")
    report = ingest(sources, workdir / "dataset", workers=workers)
    return report, dataset_info(workdir / "dataset")
