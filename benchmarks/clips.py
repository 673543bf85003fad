"""Clip loading speed: ClipDataset through a DataLoader against the decode limit and the PNG-dump layout.

    python benchmarks/clips.py [--frames 300] [--stride 2] [--workers 2]

Writes a 640x480 RealSense bag (synthetic scene), ingests it (JPEG colour, the
default), and serves 30-frame 224x224 colour clips three ways, each through a
``DataLoader`` with ``--workers`` worker processes, in one run:

- ClipDataset (reads the MCAP range of each clip, decodes, resizes to 224x224);
- the limit: decoding the same JPEG frames with the same codec and nothing else
  (the payloads already in memory; full size, and at the 1/2 size ClipDataset
  decodes at, since 320x240 still covers 224x224);
- the PNG-dump layout of the original RS-RGBD release: ``{i}_rgb.png`` per
  frame, read with OpenCV and resized to 224x224.

Machines are shared and noisy: read the ratios, measured in the same run.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from mcap.reader import make_reader
from torch.utils.data import DataLoader, Dataset

from rsdata.clips.dataset import ClipDataset
from rsdata.format.mcap_streams import decode_color_payload
from rsdata.ingest import ingest
from rsdata.samples.realsense_bag import BagSpec, frame_pixels, write_realsense_bag

SIZE = (224, 224)
GOAL_LIMIT, GOAL_PNG = 0.8, 3.0


class DecodeOnly(Dataset):
    """The limit: decode a clip's JPEG payloads (already in memory) and nothing else."""

    def __init__(self, payloads: list[bytes], clips: list[list[int]], flag: int) -> None:
        self.payloads, self.clips, self.flag = payloads, clips, flag

    def __len__(self) -> int:
        return len(self.clips)

    def __getitem__(self, i: int) -> int:
        for f in self.clips[i]:
            cv2.imdecode(np.frombuffer(self.payloads[f], np.uint8), self.flag)
        return i


class PngDump(Dataset):
    """The original release's layout: one PNG per frame, read and resized."""

    def __init__(self, folder: Path, clips: list[list[int]]) -> None:
        self.folder, self.clips = folder, clips

    def __len__(self) -> int:
        return len(self.clips)

    def __getitem__(self, i: int) -> torch.Tensor:
        frames = [cv2.resize(cv2.imread(str(self.folder / f"{f}_rgb.png")), SIZE, interpolation=cv2.INTER_AREA)
                  for f in self.clips[i]]  # a 2.9x downscale: area, as ClipDataset uses past 2x
        return torch.from_numpy(np.stack(frames)).permute(0, 3, 1, 2)


def clips_per_second(dataset: Dataset, workers: int, repeat: int = 2) -> float:
    best = float("inf")
    for _ in range(repeat):
        loader = DataLoader(dataset, batch_size=4, num_workers=workers, collate_fn=lambda batch: len(batch),
                            multiprocessing_context="fork", persistent_workers=False)
        t0 = time.perf_counter()
        n = sum(loader)
        best = min(best, time.perf_counter() - t0)
    return n / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--stride", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    cv2.setNumThreads(1)  # one decode thread per worker, for every path measured
    work = Path(tempfile.mkdtemp(prefix="rsdata-bench-clips-"))
    try:
        spec = BagSpec(frames=args.frames)
        bag = write_realsense_bag(work / "take.bag", spec)
        ingest([bag], work / "ds")
        clips = ClipDataset(work / "ds", clip_len=30, stride=args.stride, size=SIZE, keep_unlabelled=True)
        frames = [c.positions.tolist() for c in clips.clips]
        mcap = next((work / "ds" / "episodes").glob("*/streams.mcap"))
        with mcap.open("rb") as handle:
            payloads = [decode_color_payload(m.data, "jpeg")
                        for _s, _c, m in make_reader(handle).iter_messages(topics=["/color/image"])]
        png = work / "png"
        png.mkdir()
        for i in range(args.frames):
            cv2.imwrite(str(png / f"{i}_rgb.png"), cv2.cvtColor(frame_pixels(i, spec)[0], cv2.COLOR_RGB2BGR))
        print(f"{len(frames)} clips of 30 frames at 224x224 from {args.frames} 640x480 JPEG frames; "
              f"DataLoader with {args.workers} workers")
        ours = clips_per_second(clips, args.workers)
        limit_full = clips_per_second(DecodeOnly(payloads, frames, cv2.IMREAD_COLOR), args.workers)
        limit_half = clips_per_second(DecodeOnly(payloads, frames, cv2.IMREAD_REDUCED_COLOR_2), args.workers)
        png_rate = clips_per_second(PngDump(png, frames), args.workers)
        print(f"{'path':44} {'clips/s':>8} {'ours/it':>8}")
        print(f"{'ClipDataset (MCAP, JPEG, resize to 224)':44} {ours:8.1f} {1.0:8.2f}")
        print(f"{'limit: JPEG decode only, full size':44} {limit_full:8.1f} {ours / limit_full:8.2f}   goal >= {GOAL_LIMIT}")
        print(f"{'limit: JPEG decode only, 1/2 size':44} {limit_half:8.1f} {ours / limit_half:8.2f}   goal >= {GOAL_LIMIT}")
        print(f"{'PNG-dump layout ({i}_rgb.png + resize)':44} {png_rate:8.1f} {ours / png_rate:8.2f}   goal >= {GOAL_PNG}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
