"""Many short episodes: ingest of N short bags against the sum of their single-episode floors.

    python benchmarks/ingest_many.py [--episodes 200] [--frames 15] [--workers 2]

Writes ``--episodes`` librealsense-layout RGB-D bags of ``--frames`` 640x480
frames each (LZ4 chunks, IMU; 10 scene seeds, copied under distinct names) and measures, in one
run on this machine:

- each bag's floor, as ``benchmarks/ingest.py`` defines it: max(read once on one
  core, (read + encode with ingest's settings) / workers), summed over the bags;
- ``rsdata.ingest(bags, out, workers=--workers)`` of all of them at once (worker
  processes, one commit per episode), wall seconds.

The goal: ingest runs at >= 0.9x the sum of the floors (sum of floors / ingest
wall), so process start-up and commits do not dominate. The per-episode cost
beyond the floor is printed too.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ingest import Timer, encode, floor, read_bag  # noqa: E402  (benchmarks/ingest.py)

from rsdata.format.episode_writer import WriteOptions  # noqa: E402
from rsdata.ingest import ingest  # noqa: E402
from rsdata.samples.realsense_bag import BagSpec, write_realsense_bag  # noqa: E402

GOAL = 0.9
SCENES = 10  # distinct recordings (scene seeds); the rest are copies under their own names


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--frames", type=int, default=15)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="rsdata-bench-many-"))
    try:
        t0 = time.perf_counter()
        scenes = [write_realsense_bag(work / "scenes" / f"scene{k}.bag",
                                      BagSpec(frames=args.frames, compression="lz4", imu=True, seed=k))
                  for k in range(min(SCENES, args.episodes))]
        (work / "src").mkdir()
        bags = [Path(shutil.copyfile(scenes[k % len(scenes)], work / "src" / f"ep{k:03d}.bag"))
                for k in range(args.episodes)]
        size = sum(b.stat().st_size for b in bags)
        print(f"{args.episodes} bags of {args.frames} frames 640x480 RGB-D + IMU, lz4 chunks, "
              f"{size / 2**20:.0f} MiB in all (written in {time.perf_counter() - t0:.0f} s); --workers {args.workers}")
        floors, reads, encodes = 0.0, 0.0, 0.0
        for bag in bags:
            read_t, colour, depth = read_bag(bag)
            enc_t = encode(colour, depth, "jpeg")
            floors += floor(read_t.wall, enc_t.wall, args.workers)
            reads, encodes = reads + read_t.wall, encodes + enc_t.wall
        with Timer() as ing:
            report = ingest(bags, work / "ds", WriteOptions(codec="jpeg"), workers=args.workers)
        assert not report.failed, report.failed
        ratio = floors / ing.wall
        print(f"sum of single-episode floors: {floors:.2f} s (read {reads:.2f} s, encode {encodes:.2f} s)")
        print(f"ingest of all {args.episodes}: {ing.wall:.2f} s wall, {ing.cpu:.2f} s CPU in this process")
        print(f"speed = sum of floors / ingest = {ratio:.2f}   goal >= {GOAL} ({'met' if ratio >= GOAL else 'NOT met'})")
        print(f"beyond the floor: {(ing.wall - floors) / args.episodes * 1e3:.0f} ms an episode")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
