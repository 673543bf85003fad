"""Scale: time and peak memory of ingest, validate, ``rsdata clips`` and ClipDataset as an episode grows.

    python benchmarks/scale.py [--frames 900] [--factors 1,2,4] [--work DIR]

For each factor F it writes one RealSense bag of ``F x frames`` 640x480 RGB-D frames
at 30 fps with the D435i's IMU (200 Hz accel, 400 Hz gyro) (rsdata/samples/realsense_bag.py;
900 frames = 30 s = 1.4 GB of raw bag), then runs each step in its own child process and reads that process's peak
resident memory from ``os.wait4`` (``ru_maxrss``, which covers the processes it
waited for too):

- ingest: ``rsdata ingest BAG --out DS`` (one worker, JPEG colour, the default);
- validate: ``rsdata validate DS`` (integrity: manifest hashes, the MCAP scan, row counts; label checks);
- clips: ``rsdata clips DS --unlabelled --json`` (the clip index, window 30, stride 15);
- load: a ClipDataset (30-frame clips, stride 30: every frame once, colour + depth at
  224x224) read clip by clip in the child process, no DataLoader workers.

It prints time and peak RSS per step and length, and the growth ratios against the
first length (time should grow like the length, memory not at all). The bag of a
length is deleted once ingested. Frames repeat every 90 (3 s) so that writing
the bag is not dominated by drawing synthetic pixels; every frame is still
encoded, written, hashed, checked and decoded.

On 2 idle cores the default factors 1, 2, 4 take about 4 minutes, and
``--factors 1,4,16`` (14,400 frames, 22 GB of bag at 16x: that much free disk)
about 12 minutes; writing the bags and ingest are most of it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RSDATA = [sys.executable, "-m", "rsdata"]
STEPS = ("ingest", "validate", "clips", "load")
VALIDATE_GOAL_MB = 400

WRITE_BAG = """
import functools, sys
from pathlib import Path
from rsdata.samples import realsense_bag as rb
pixels = functools.lru_cache(maxsize=90)(lambda i: rb.synth_frame(i, 640, 480, 0))
rb.frame_pixels = lambda i, spec: pixels(i % 90)
rb.write_realsense_bag(Path(sys.argv[1]), rb.BagSpec(frames=int(sys.argv[2]), imu=True))
"""

LOAD = """
import sys
from rsdata.clips.dataset import ClipDataset
ds = ClipDataset(sys.argv[1], clip_len=30, stride=30, streams=("color", "depth"), keep_unlabelled=True)
frames = sum(int(ds[i]["mask"].sum()) for i in range(len(ds)))
print(f"{len(ds)} clips, {frames} frames", file=sys.stderr)
"""


def measured(cmd: list[str], **kwargs: object) -> tuple[float, float]:
    """Run ``cmd``; return (seconds, peak RSS in MB of it and the processes it waited for)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, **kwargs)  # type: ignore[call-overload]
    _pid, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, cmd))} exited {proc.returncode}")
    return seconds, usage.ru_maxrss / 1024  # KiB on Linux


def one_length(work: Path, frames: int) -> dict[str, tuple[float, float]]:
    bag, ds = work / f"take{frames}.bag", work / f"ds{frames}"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", WRITE_BAG, str(bag), str(frames)], check=True)
    print(f"  {frames} frames: bag of {bag.stat().st_size / 1e9:.1f} GB written in {time.perf_counter() - t0:.0f} s",
          flush=True)
    out = {"ingest": measured([*RSDATA, "ingest", str(bag), "--out", str(ds)])}
    bag.unlink()
    out["validate"] = measured([*RSDATA, "validate", str(ds)])
    out["clips"] = measured([*RSDATA, "clips", str(ds), "--unlabelled", "--json"])
    out["load"] = measured([sys.executable, "-c", LOAD, str(ds)])
    shutil.rmtree(ds)
    return out


def report(frames: int, factors: list[int], results: dict[int, dict[str, tuple[float, float]]]) -> None:
    print(f"\n{'step':9s} " + " ".join(f"{f'{f}x = {f * frames} fr':>22s}" for f in factors)
          + f"   {'time ratio':>14s} {'RSS ratio':>12s}")
    first, last = factors[0], factors[-1]
    for step in STEPS:
        cells = " ".join(f"{results[f][step][0]:8.1f} s {results[f][step][1]:7.0f} MB " for f in factors)
        t_ratio = results[last][step][0] / results[first][step][0]
        m_ratio = results[last][step][1] / results[first][step][1]
        print(f"{step:9s} {cells}  {t_ratio:6.2f} (x{last // first}) {m_ratio:8.2f}")
    worst = max(results[f]["validate"][1] for f in factors)
    print(f"\nvalidate peak RSS at most {worst:.0f} MB (goal < {VALIDATE_GOAL_MB} MB: "
          f"{'met' if worst < VALIDATE_GOAL_MB else 'NOT met'})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=900, help="Frames at 1x (at least 900 for the issue's figures).")
    parser.add_argument("--factors", default="1,2,4", help="Comma-separated length factors.")
    parser.add_argument("--work", type=Path, default=None, help="Work folder (default: a temporary one).")
    parser.add_argument("--json", type=Path, default=None, help="Also write the figures to this JSON file.")
    args = parser.parse_args()
    factors = [int(f) for f in args.factors.split(",")]
    work = args.work or Path(tempfile.mkdtemp(prefix="rsdata-scale-"))
    work.mkdir(parents=True, exist_ok=True)
    results = {}
    try:
        for f in factors:
            results[f] = one_length(work, f * args.frames)
            print("  " + ", ".join(f"{s} {t:.1f} s / {m:.0f} MB" for s, (t, m) in results[f].items()), flush=True)
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    report(args.frames, factors, results)
    if args.json:
        args.json.write_text(json.dumps({str(f): r for f, r in results.items()}, indent=2) + "\n")


if __name__ == "__main__":
    main()
