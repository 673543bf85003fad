"""Ingest speed and size against a floor measured in the same run.

    python benchmarks/ingest.py [--frames 300] [--compression lz4] [--workers 2] [--repeat 3]

Writes a 640x480 RGB-D RealSense bag (librealsense layout, synthetic scene with
sensor noise) and measures, in one process on this machine:

- read: reading and decompressing every chunk of the bag once, then
  deserialising every message with rosbags, on one core (the least any reader of
  the bag does; rosbags' own ``Reader.messages`` decompresses chunks again), IMU
  and KeyValue messages with the struct parser ingest uses for them
  (``rsdata.converters.ros1_plain``, faster than rosbags');
- encode: encoding the same frames once, serially on one thread, with the same
  codec settings ingest uses: colour JPEG q90 / PNG level 1 (OpenCV, RGB->BGR
  included) or libx264 (its own threads, CPU time), and the MCAP chunk
  compression (zstd at its default level over ~1 MiB chunks of depth and of
  colour payloads, with their CRC32, as ``mcap.writer`` does);
- floor = max(read, (read + encode) / workers): the source read is one serial
  stream; everything else can at best be spread evenly over the workers. Given
  in wall seconds (each part timed on its own, in the same run, so the load of a
  shared machine inflates it as it inflates ingest) and in CPU seconds (a strict
  lower bound on any machine);
- ingest: ``rsdata.ingest`` of the same bag with ``--workers``, per codec, wall
  and CPU seconds (CPU: this process, every thread);
- bytes per frame against the raw frame and the RS-RGBD PNG-dump layout
  ({i}_rgb.png + float64 {i}_depth.npy), the latter measured on 20 frames;
- random access: mean time to decode one colour frame at a random index.

Each round measures the floor parts and every ingest once; the figures are the
medians over ``--repeat`` rounds and the ratios the medians of the per-round
ratios. Machines are shared and noisy: read the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import functools
import shutil
import statistics
import tempfile
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zstandard
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rsdata.converters import ros1_plain
from rsdata.dataset import Dataset
from rsdata.format.codecs import DEFAULT_JPEG_QUALITY, H264Encoder, encode_still
from rsdata.format.episode_writer import CHUNK_SIZE, WriteOptions
from rsdata.ingest import ingest
from rsdata.samples.realsense_bag import BagSpec, frame_pixels, write_realsense_bag

GOAL_RATIO = 1.25
GOAL_DISK = 5.0
CODECS = ("jpeg", "h264", "png")


class Timer:
    """Wall and CPU (this process, all threads) seconds of a block."""

    def __enter__(self) -> Timer:
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def read_bag(bag: Path) -> tuple[Timer, list[np.ndarray], list[np.ndarray]]:
    """Read the bag once and deserialise every message with rosbags, on one thread: the timer and the images.

    The least any reader does: every chunk read and decompressed once (rosbags'
    chunk table and decompressor), then every message deserialised once (rosbags'
    typestore; IMU and KeyValue by ingest's struct parser). ``Reader.messages`` itself decompresses a chunk again whenever
    equal-time messages straddle a chunk boundary (five times a chunk here), so the
    raw messages are gathered untimed and only their deserialisation is timed.
    """
    colour, depth = [], []
    with Reader(bag) as reader:
        ts = _typestore(tuple((c.msgtype, c.msgdef.data) for c in reader.connections))
        raws = [(conn.msgtype, ros1_plain.PARSERS.get(conn.digest), raw) for conn, _t, raw in reader.messages()]
        for msgtype, raw in {t: r for t, _p, r in raws}.items():  # rosbags compiles a deserialiser on first use
            ts.deserialize_ros1(raw, msgtype)
        chunks = [reader.chunks[info.pos] for info in sorted(reader.chunk_infos, key=lambda i: i.pos)]
        with bag.open("rb") as handle, Timer() as unpack:
            for chunk in chunks:
                handle.seek(chunk.datapos)
                chunk.decompressor(handle.read(chunk.datasize))
        with Timer() as deser:
            for msgtype, plain, raw in raws:
                if plain is not None:  # IMU and KeyValue: the struct parse ingest uses, faster than rosbags'
                    plain(raw)
                    continue
                msg = ts.deserialize_ros1(raw, msgtype)
                if msgtype == "sensor_msgs/msg/Image":
                    (depth if msg.encoding == "mono16" else colour).append(msg.data)
    timer = Timer()
    timer.wall, timer.cpu = unpack.wall + deser.wall, unpack.cpu + deser.cpu
    colour = [c.reshape(480, 640, 3) for c in colour]
    depth = [d.view(np.uint16).reshape(480, 640) for d in depth]
    return timer, colour, depth


@functools.lru_cache(maxsize=8)
def _typestore(defs: tuple[tuple[str, str], ...]) -> Any:
    """One typestore per set of message definitions, so a reader of many bags compiles its deserialisers once."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    types = {}
    for msgtype, msgdef in defs:
        types.update(get_types_from_msg(msgdef, msgtype))
    ts.register(types)
    return ts


def compress_chunks(payloads: list[bytes]) -> None:
    """zstd (default level) + CRC32 of the payloads grouped into ~CHUNK_SIZE chunks, as the MCAP writer does."""
    group: list[bytes] = []
    size = 0
    for p in payloads:
        group.append(p)
        size += len(p)
        if size >= CHUNK_SIZE:
            data = b"".join(group)
            zstandard.compress(data)
            zlib.crc32(data)
            group, size = [], 0
    if group:
        data = b"".join(group)
        zstandard.compress(data)
        zlib.crc32(data)


def encode(colour: list[np.ndarray], depth: list[np.ndarray], codec: str) -> Timer:
    """Encode every frame once, serially, with ingest's codec settings (see the module docstring)."""
    with Timer() as timer:
        if codec == "h264":
            enc = H264Encoder(640, 480, 30.0)
            packets = [p.data for img in colour for p in enc.encode(img)] + [p.data for p in enc.flush()]
        else:
            packets = [encode_still(img, codec, DEFAULT_JPEG_QUALITY) for img in colour]
        compress_chunks(packets)
        compress_chunks([d.tobytes() for d in depth])
    return timer


def encode_threads(colour: list[np.ndarray], depth: list[np.ndarray], codec: str, workers: int) -> Timer:
    """``encode`` of the frames split into ``workers`` parts, each on its own thread (OpenCV and zstd release
    the GIL): what this machine's cores give the floor's encode work when it runs in parallel (context only)."""
    parts = [(colour[k::workers], depth[k::workers]) for k in range(workers)]
    with Timer() as timer, ThreadPoolExecutor(workers) as pool:
        list(pool.map(lambda part: encode(part[0], part[1], codec), parts))
    return timer


def png_dump_bytes(spec: BagSpec, root: Path, sample: int = 20) -> float:
    """Mean bytes per frame of the RS-RGBD PNG-dump layout, measured on ``sample`` frames."""
    root.mkdir()
    total = 0
    for i in range(sample):
        rgb, depth = frame_pixels(i, spec)
        cv2.imwrite(str(root / f"{i}_rgb.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        np.save(root / f"{i}_depth.npy", depth.astype(np.float64) * 0.001)
        total += (root / f"{i}_rgb.png").stat().st_size + (root / f"{i}_depth.npy").stat().st_size
    return total / sample


def colour_message_bytes(mcap: Path) -> int:
    from mcap.reader import make_reader

    with mcap.open("rb") as handle:
        return sum(len(m.data) for _s, _c, m in make_reader(handle).iter_messages(topics=["/color/image"]))


def random_access_ms(dataset: Path, n: int, trials: int = 40) -> float:
    ep = Dataset(dataset).episode(0)
    rng = np.random.default_rng(0)
    ep.color(0)  # open the MCAP and read its summary once
    t0 = time.perf_counter()
    for i in rng.integers(0, n, trials):
        ep.color(int(i))
    return (time.perf_counter() - t0) / trials * 1e3


def floor(read_s: float, encode_s: float, workers: int) -> float:
    """The least time ingest can take: the serial read, or all the work spread over the workers."""
    return max(read_s, (read_s + encode_s) / workers)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--compression", default="lz4", choices=["none", "bz2", "lz4"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3, help="rounds; medians are reported")
    parser.add_argument("--codecs", default=",".join(CODECS), help="comma-separated subset of jpeg,h264,png")
    args = parser.parse_args()
    codec_list = [c for c in args.codecs.split(",") if c]

    work = Path(tempfile.mkdtemp(prefix="rsdata-bench-"))
    try:
        spec = BagSpec(frames=args.frames, compression=args.compression, imu=True)
        bag = write_realsense_bag(work / "bench.bag", spec)
        raw_frame = 640 * 480 * 3 + 640 * 480 * 2
        print(f"bag: {args.frames} frames 640x480 RGB-D + IMU, {args.compression} chunks, {bag.stat().st_size / 2**20:.1f} MiB; "
              f"--workers {args.workers}; median of {args.repeat} rounds")
        png_dump = png_dump_bytes(spec, work / "pngdump")
        rounds: list[dict[str, dict[str, float]]] = []
        out: dict[str, Path] = {}
        warm = work / "warm"  # the first ingest in a process imports pandas, pyarrow.compute, ...: not timed
        ingest([bag], warm, WriteOptions(codec=codec_list[0]), workers=args.workers)
        shutil.rmtree(warm)
        for _ in range(args.repeat):
            read_t, colour, depth = read_bag(bag)
            row: dict[str, dict[str, float]] = {"read": {"wall": read_t.wall, "cpu": read_t.cpu}}
            for codec in codec_list:
                enc_t = encode(colour, depth, codec)
                par_t = encode_threads(colour, depth, codec, args.workers) if codec != "h264" else enc_t
                shutil.rmtree(work / f"ds-{codec}", ignore_errors=True)
                with Timer() as ing:
                    report = ingest([bag], work / f"ds-{codec}", WriteOptions(codec=codec), workers=args.workers)
                assert not report.failed, report.failed
                out[codec] = work / f"ds-{codec}"
                row[codec] = {"enc_wall": enc_t.wall, "enc_cpu": enc_t.cpu, "wall": ing.wall, "cpu": ing.cpu,
                              "par_wall": par_t.wall,
                              "floor_wall": floor(read_t.wall, enc_t.wall, args.workers),
                              "floor_cpu": floor(read_t.cpu, enc_t.cpu, args.workers)}
            del colour, depth
            rounds.append(row)

        def med(key: str, field: str) -> float:
            return statistics.median(r[key][field] for r in rounds)

        print(f"read once (chunks decompressed once) + deserialise (rosbags; IMU, KeyValue: struct) (1 core): {med('read', 'wall'):.2f} s wall, {med('read', 'cpu'):.2f} s CPU")
        print(f"PNG-dump layout: {png_dump / 1e6:.2f} MB/frame; raw frame {raw_frame / 1e6:.2f} MB")
        print()
        print(f"{'codec':6} {'encode s':>8} {'floor s':>8} {'ingest s':>9} {'ratio':>6} {'goal':>6} "
              f"{'CPU floor':>9} {'CPU s':>6} {'CPU/work':>8} {'B/frame':>8} {'vs raw':>7} {'vs PNG dump':>11} "
              f"{'goal':>5} {'random ms':>9} {'colour B/frame':>14}")
        for codec in codec_list:
            ratio = statistics.median(r[codec]["wall"] / r[codec]["floor_wall"] for r in rounds)
            work_ratio = statistics.median(r[codec]["cpu"] / (r["read"]["cpu"] + r[codec]["enc_cpu"]) for r in rounds)
            beaten = [r for r in rounds if r[codec]["wall"] < min(r[codec]["floor_wall"], r[codec]["floor_cpu"])]
            ds = Dataset(out[codec])
            colour_bytes = colour_message_bytes(ds.episode(0).mcap_path) / args.frames
            per_frame = sum(f.stat().st_size for f in ds.episode(0).dir.iterdir()) / args.frames
            ms = random_access_ms(out[codec], args.frames)
            print(f"{codec:6} {med(codec, 'enc_wall'):8.2f} {med(codec, 'floor_wall'):8.2f} {med(codec, 'wall'):9.2f} "
                  f"{ratio:6.2f} {'<=' + str(GOAL_RATIO):>6} {med(codec, 'floor_cpu'):9.2f} {med(codec, 'cpu'):6.2f} "
                  f"{work_ratio:8.2f} {per_frame:8.0f} {raw_frame / per_frame:6.1f}x {png_dump / per_frame:10.1f}x "
                  f"{'>=' + str(int(GOAL_DISK)):>5} {ms:9.2f} {colour_bytes:14.0f}")
            if beaten:
                print(f"warning: {codec} ingest beat its floor in {len(beaten)} round(s): the floor is wrong, fix it")
        print()
        print("ratio = ingest wall s / floor wall s (median of rounds); CPU/work = ingest CPU s / (read + encode) CPU s")
        for codec in (c for c in codec_list if c != "h264"):
            scale = med(codec, "enc_wall") / med(codec, "par_wall")
            print(f"context, {codec}: the floor's encode on {args.workers} threads takes {med(codec, 'par_wall'):.2f} s, "
                  f"{scale:.2f}x faster than on one (the floor assumes {args.workers:.2f}x)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
