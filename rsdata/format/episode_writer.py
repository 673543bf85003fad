"""Write one episode folder (MCAP + Parquet tables) from a :class:`Recording`.

The folder is written in a temporary place chosen by the caller; committing it
(rename + manifest) is the ingest stage's job. Reading the source, encoding
colour and compressing MCAP chunks overlap: a reader thread prefetches frames,
a thread pool encodes JPEG/PNG, libx264 runs its own threads for H.264.
"""

from __future__ import annotations

import hashlib
import json
import queue
import shutil
import threading
from array import array
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from rsdata import __version__
from rsdata.errors import SourceError
from rsdata.format import align, chunking, codecs, mcap_streams, tables
from rsdata.format.chunking import GroupedWriter
from rsdata.format.layout import MCAP, SCRATCH, TABLE_FILES
from rsdata.format.mcap_parallel import ParallelChunkWriter
from rsdata.format.records import COLOR, COLOR_CODECS, DEPTH, Frame, JointTrajectory, Recording, StreamSpec

DEFAULT_CODEC = "jpeg"
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
CHUNK_SIZE = 1024 * 1024  # small chunks: random access decompresses ~1 MiB (measured: 2x faster than 4 MiB)


@dataclass(frozen=True)
class WriteOptions:
    """How an episode is encoded; stored in the manifest with the episode."""

    codec: str = DEFAULT_CODEC
    jpeg_quality: int = codecs.DEFAULT_JPEG_QUALITY
    gop: int = codecs.DEFAULT_GOP
    crf: int = codecs.DEFAULT_CRF
    workers: int = 1

    def as_dict(self) -> dict[str, Any]:
        """The options that change the written bytes (not ``workers``)."""
        d = asdict(self)
        d.pop("workers")
        return d


class _Nullable:
    """An int64 column that may hold None, 9 bytes a value (values + validity), not a Python object each."""

    def __init__(self) -> None:
        self.values: array[int] = array("q")
        self.valid = bytearray()

    def append(self, value: int | None) -> None:
        self.values.append(0 if value is None else value)
        self.valid.append(value is not None)

    def all_valid(self) -> bool:
        return self.valid.count(0) == 0

    def arrow(self) -> pa.Array:
        mask = np.frombuffer(self.valid, np.uint8) == 0
        return pa.array(np.frombuffer(self.values, np.int64), type=pa.int64(), mask=mask if mask.any() else None)


def _repeated(text: str, n: int) -> pa.Array:
    """A string column holding ``text`` ``n`` times (the episode id, a stream or sensor name)."""
    return pa.repeat(pa.scalar(text, pa.string()), n)


@dataclass
class _StreamRows:
    """What the frames table needs of a stream's frames, kept as typed arrays.

    An episode's frames are held until the table is written at its end, so they
    are kept compact (~33 bytes a frame) rather than as Python ints (~150).
    """

    timestamps: array[int] = field(default_factory=lambda: array("q"))
    sensor: _Nullable = field(default_factory=_Nullable)
    counters: _Nullable = field(default_factory=_Nullable)
    keyframes: array[int] = field(default_factory=lambda: array("q"))


def _prefetch(frames: Iterator[Frame], depth: int = 16) -> Iterator[Frame]:
    """Run the source iterator in a thread so decoding overlaps encoding and writing.

    ``depth`` bounds the decoded frames in flight (~1 MB each at 640x480): 16 keep
    the encoders fed (measured: as fast as 64) and peak memory low.
    """
    box: queue.Queue[Any] = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def pump() -> None:
        try:
            for item in frames:
                if stop.is_set():
                    return
                box.put(item)
            box.put(done)
        except BaseException as exc:  # handed to the consumer, re-raised there
            box.put(exc)

    thread = threading.Thread(target=pump, name="rsdata-prefetch", daemon=True)
    thread.start()
    try:
        while True:
            item = box.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        while thread.is_alive():
            try:
                box.get_nowait()
            except queue.Empty:
                thread.join(0.05)


class _ColorEncoder:
    """Encodes the colour frames of one stream in order, with bounded parallelism."""

    def __init__(self, spec: StreamSpec, options: WriteOptions, pool: ThreadPoolExecutor) -> None:
        self.codec = options.codec
        self._options = options
        self._pool = pool
        self._h264: codecs.H264Encoder | None = None
        self._spec = spec

    def submit(self, image: np.ndarray) -> Future[list[codecs.EncodedFrame]] | list[codecs.EncodedFrame]:
        if self.codec == "h264":
            if self._h264 is None:
                self._h264 = codecs.H264Encoder(
                    image.shape[1], image.shape[0], self._spec.fps or 30.0, self._options.gop, self._options.crf
                )
            return self._h264.encode(image)
        quality = self._options.jpeg_quality
        return self._pool.submit(lambda: [codecs.EncodedFrame(codecs.encode_still(image, self.codec, quality), True)])

    def flush(self) -> list[codecs.EncodedFrame]:
        return self._h264.flush() if self._h264 is not None else []


class EpisodeWriter:
    """Streams a recording into ``out_dir``; call :meth:`write` once."""

    def __init__(self, recording: Recording, out_dir: Path, options: WriteOptions) -> None:
        if options.codec not in COLOR_CODECS:
            raise ValueError(f"unknown colour codec {options.codec!r} (choose from {', '.join(COLOR_CODECS)})")
        self.recording = recording
        self.out_dir = out_dir
        self.options = options
        self._specs = {s.name: s for s in recording.streams}
        self._rows: dict[str, _StreamRows] = {name: _StreamRows() for name in self._specs}
        self.digests: dict[str, str] = {}  # file name -> sha256 of what was written, once written

    def write(self, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
        """Write the MCAP and the tables; return the episode row."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        scratch = self.out_dir / SCRATCH
        scratch.mkdir(exist_ok=True)
        self.recording.scratch = scratch  # a one-pass converter keeps its IMU there (rsdata.format.imu_spill)
        try:
            return self._write(progress)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
            self.recording.scratch = None

    def _write(self, progress: Callable[[int], None] | None) -> dict[str, Any]:
        workers = max(1, self.options.workers)
        with (self.out_dir / MCAP).open("wb") as file, \
                ThreadPoolExecutor(max_workers=workers, thread_name_prefix="rsdata-compress") as compress:
            handle = _HashingFile(file)
            raw = ParallelChunkWriter(handle, pool=compress, depth=2 * workers, chunk_size=CHUNK_SIZE,
                                      compression=CompressionType.ZSTD)
            raw.start(profile=mcap_streams.PROFILE, library=f"rsdata {__version__}")
            writer = _ThreadedWriter(raw, CHUNK_SIZE)
            try:
                channels = mcap_streams.ChannelRegistry(writer)
                imu_known = bool(self.recording.imu)
                side = self._side_streams(writer, channels)
                self._write_frames(writer, channels, progress, side)
                side.write_until(None)
                if not imu_known and self.recording.imu:
                    self._late_imu(writer, channels)
                writer.add_metadata("rsdata.episode", self._mcap_metadata())
                writer.finish()
            finally:
                writer.stop()
        self.digests = {MCAP: handle.hexdigest()}
        frames = self._frames_table()
        pq.write_table(frames, self.out_dir / TABLE_FILES["frames"])
        if self.recording.joints is not None:
            pq.write_table(joints_table(self.recording.episode, self.recording.joints), self.out_dir / TABLE_FILES["joints"])
        if self.recording.imu:
            self._write_imu_table(self.out_dir / TABLE_FILES["imu"])
        row = self._episode_row(frames)
        pq.write_table(pa.Table.from_pylist([row], schema=tables.EPISODE), self.out_dir / TABLE_FILES["episode"])
        return row

    # -- camera streams -------------------------------------------------------------------------

    def _register_streams(self, channels: mcap_streams.ChannelRegistry) -> None:
        for spec in self.recording.streams:
            meta = {"stream": spec.name, "kind": spec.kind, "fps": f"{spec.fps or 0:g}"}
            if spec.depth_scale is not None:
                meta["depth_scale_m_per_unit"] = repr(spec.depth_scale)
            topic = mcap_streams.image_topic(spec.name)
            if spec.kind == COLOR:
                meta["codec"] = self.options.codec
                channels.protobuf(topic, mcap_streams.color_message_class(self.options.codec), meta)
            else:
                channels.protobuf(topic, RawImage, meta)
            if spec.intrinsics is not None:
                channels.protobuf(mcap_streams.calibration_topic(spec.name), CameraCalibration)

    def _write_frames(
        self,
        writer: GroupedWriter,
        channels: mcap_streams.ChannelRegistry,
        progress: Callable[[int], None] | None,
        side: SideStreams,
    ) -> None:
        self._register_streams(channels)
        pending: deque[tuple[str, int, Any]] = deque()
        encoders: dict[str, _ColorEncoder] = {}
        workers = max(1, self.options.workers)
        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="rsdata-encode") as pool:
            for frame in _prefetch(self.recording.frames()):
                spec = self._check(frame)
                side.write_until(frame.timestamp_ns)
                rows = self._rows[spec.name]
                index = len(rows.timestamps)
                if index == 0 and spec.intrinsics is not None:
                    msg = mcap_streams.calibration_message(spec.name, frame.timestamp_ns, spec.intrinsics)
                    self._add(writer, channels, mcap_streams.calibration_topic(spec.name), frame.timestamp_ns, 0, msg)
                rows.timestamps.append(frame.timestamp_ns)
                rows.sensor.append(frame.sensor_timestamp_ns)
                rows.counters.append(frame.frame_counter)
                if spec.kind == COLOR:
                    encoder = encoders.setdefault(spec.name, _ColorEncoder(spec, self.options, pool))
                    pending.append((spec.name, index, encoder.submit(frame.image)))
                else:
                    rows.keyframes.append(index)
                    data = mcap_streams.raw_image_bytes(spec.name, frame.timestamp_ns, frame.image)
                    writer.add_message(channel_id=channels.channels[mcap_streams.image_topic(spec.name)],
                                       log_time=frame.timestamp_ns, publish_time=frame.timestamp_ns, sequence=index,
                                       data=data)
                while pending and (len(pending) > 4 * workers or _ready(pending[0][2])):
                    self._drain_one(writer, channels, pending)
                if progress is not None:
                    progress(1)
            while pending:
                self._drain_one(writer, channels, pending)
            for name, encoder in encoders.items():
                self._write_color(writer, channels, name, encoder.flush())
        h264_counts = {n: len(self._rows[n].keyframes) for n in encoders}
        for name, written in h264_counts.items():
            if written != len(self._rows[name].timestamps):
                raise SourceError(f"{name}: encoder returned {written} of {len(self._rows[name].timestamps)} frames")

    def _drain_one(self, writer: GroupedWriter, channels: mcap_streams.ChannelRegistry, pending: deque) -> None:
        name, _index, result = pending.popleft()
        packets = result.result() if isinstance(result, Future) else result
        self._write_color(writer, channels, name, packets)

    def _write_color(
        self, writer: GroupedWriter, channels: mcap_streams.ChannelRegistry, name: str, packets: list[codecs.EncodedFrame]
    ) -> None:
        rows = self._rows[name]
        for packet in packets:
            index = len(rows.keyframes)
            ts = rows.timestamps[index]
            rows.keyframes.append(index if packet.keyframe else rows.keyframes[-1])
            msg = mcap_streams.color_message(name, ts, packet.data, self.options.codec)
            self._add(writer, channels, mcap_streams.image_topic(name), ts, index, msg)

    def _check(self, frame: Frame) -> StreamSpec:
        spec = self._specs.get(frame.stream)
        where = f"{frame.stream} frame {len(self._rows[frame.stream].timestamps) if spec else '?'}"
        if spec is None:
            raise SourceError(f"frame of undeclared stream {frame.stream!r}", self.recording.source, where)
        if frame.image.shape[:2] != (spec.height, spec.width):
            raise SourceError(
                f"image is {frame.image.shape[1]}x{frame.image.shape[0]}, stream declares {spec.width}x{spec.height}",
                self.recording.source,
                where,
            )
        previous = self._rows[spec.name].timestamps
        if previous and frame.timestamp_ns < previous[-1]:
            raise SourceError("timestamp goes back in time", self.recording.source, where)
        if frame.timestamp_ns < 0:
            raise SourceError("negative timestamp", self.recording.source, where)
        for what, value in (("timestamp", frame.timestamp_ns), ("sensor timestamp", frame.sensor_timestamp_ns),
                            ("frame counter", frame.frame_counter)):
            if value is not None and not _INT64_MIN <= value <= _INT64_MAX:
                raise SourceError(f"{what} {value} does not fit in 64 bits", self.recording.source, where)
        return spec

    @staticmethod
    def _add(writer: GroupedWriter, channels: mcap_streams.ChannelRegistry, topic: str, ns: int, seq: int, msg: Any) -> None:
        writer.add_message(
            channel_id=channels.channels[topic], log_time=ns, publish_time=ns, sequence=seq, data=msg.SerializeToString()
        )

    # -- other rates ----------------------------------------------------------------------------

    def _side_streams(self, writer: GroupedWriter, channels: mcap_streams.ChannelRegistry) -> SideStreams:
        """Joint and IMU samples, written interleaved with the frames in time order.

        Interleaving keeps every MCAP chunk short in time, so random access to a frame
        never has to decompress a chunk that spans the whole episode.
        """
        side = SideStreams(writer)
        if self.recording.joints is not None and len(self.recording.joints):
            add_joints(side, channels, self.recording.joints)
        for samples in self.recording.imu:
            channel = channels.json(mcap_streams.imu_topic(samples.sensor), mcap_streams.IMU_JSON_SCHEMA)
            blocks = list(samples.blocks())  # known before the frames: a converter that holds them in memory
            stamps, xyz = np.concatenate([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks])

            def imu_payload(i: int, t: np.ndarray = stamps, v: np.ndarray = xyz) -> bytes:
                return mcap_streams.imu_payload(int(t[i]), v[i])

            side.add(channel, stamps, imu_payload)
        return side

    def _late_imu(self, writer: GroupedWriter, channels: mcap_streams.ChannelRegistry) -> None:
        """IMU samples a one-pass converter gathered while its frames were read, in chunks of their own.

        Written after the frames, they get their own chunk group, so no colour or
        depth chunk spans the episode and a frame read never decompresses them.
        """
        for samples in self.recording.imu:
            topic = mcap_streams.imu_topic(samples.sensor)
            channel = channels.json(topic, mcap_streams.IMU_JSON_SCHEMA, group=f"late:{topic}")
            i = 0
            for stamps, xyz in samples.blocks():
                for j in range(len(stamps)):
                    t = int(stamps[j])
                    writer.add_message(channel_id=channel, log_time=t, publish_time=t, sequence=i,
                                       data=mcap_streams.imu_payload(t, xyz[j]))
                    i += 1

    # -- tables ---------------------------------------------------------------------------------

    def _frames_table(self) -> pa.Table:
        stamps = {n: np.frombuffer(r.timestamps, np.int64) for n, r in self._rows.items()}
        pairs = self._pairs(stamps)
        parts = []
        for name, rows in self._rows.items():
            n = len(rows.timestamps)
            spec = self._specs[name]
            counters = np.frombuffer(rows.counters.values, np.int64) if rows.counters.all_valid() else None
            pair = pairs.get(name)
            parts.append(pa.table(
                {
                    "episode": _repeated(self.recording.episode, n),
                    "stream": _repeated(name, n),
                    "frame_index": np.arange(n, dtype=np.int32),
                    "timestamp_ns": stamps[name],
                    "sensor_timestamp_ns": rows.sensor.arrow(),
                    "frame_counter": rows.counters.arrow(),
                    "gap_before": align.gaps_before(stamps[name], counters, spec.fps),
                    "keyframe_index": np.asarray(rows.keyframes, dtype=np.int32),
                    "pair_index": pa.nulls(n, pa.int32()) if pair is None
                    else pa.array(pair.astype(np.int32), type=pa.int32(), mask=pair < 0),
                    "command": pa.nulls(n, pa.string()),
                    "action": pa.nulls(n, pa.string()),
                },
                schema=tables.FRAMES,
            ))
        return pa.concat_tables(parts) if parts else tables.FRAMES.empty_table()

    def _pairs(self, stamps: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if COLOR not in stamps or DEPTH not in stamps:
            return {}
        tol = align.pairing_tolerance_ns(self._specs[COLOR].fps, self._specs[DEPTH].fps)
        return {
            COLOR: align.pair_nearest(stamps[COLOR], stamps[DEPTH], tol),
            DEPTH: align.pair_nearest(stamps[DEPTH], stamps[COLOR], tol),
        }

    def _write_imu_table(self, path: Path) -> None:
        """The ``imu`` table, sensor by sensor, a block at a time (samples kept on disk are not loaded whole)."""
        with pq.ParquetWriter(path, tables.IMU) as out:
            for s in self.recording.imu:
                for stamps, xyz in s.blocks():
                    n = len(stamps)
                    out.write_table(pa.table(
                        {
                            "episode": _repeated(self.recording.episode, n),
                            "sensor": _repeated(s.sensor, n),
                            "timestamp_ns": stamps,
                            "x": xyz[:, 0],
                            "y": xyz[:, 1],
                            "z": xyz[:, 2],
                        },
                        schema=tables.IMU,
                    ))

    def _episode_row(self, frames: pa.Table) -> dict[str, Any]:
        rec = self.recording
        times = [t for r in self._rows.values() if r.timestamps for t in (r.timestamps[0], r.timestamps[-1])]  # ordered
        if rec.joints is not None and len(rec.joints):
            times += [int(rec.joints.timestamp_ns[0]), int(rec.joints.timestamp_ns[-1])]
        for s in rec.imu:
            if len(s):
                times += list(s.span())
        start, end = (min(times), max(times)) if times else (0, 0)
        main = self._specs.get(COLOR) or self._specs.get(DEPTH)
        depth = self._specs.get(DEPTH)
        dropped = pc.sum(frames.column("gap_before")).as_py() or 0
        return {
            "episode": rec.episode,
            "source": str(rec.source),
            "source_kind": rec.kind,
            "start_ns": start,
            "end_ns": end,
            "duration_s": (end - start) / 1e9,
            "color_frames": len(self._rows[COLOR].timestamps) if COLOR in self._rows else 0,
            "depth_frames": len(self._rows[DEPTH].timestamps) if DEPTH in self._rows else 0,
            "joint_samples": len(rec.joints) if rec.joints is not None else 0,
            "imu_samples": sum(len(s) for s in rec.imu),
            "dropped_frames": int(dropped),
            "lost_frames": int(sum(rec.lost_frames.values())),
            "color_codec": self.options.codec if COLOR in self._specs else None,
            "width": main.width if main else None,
            "height": main.height if main else None,
            "fps": main.fps if main else None,
            "depth_scale": depth.depth_scale if depth else None,
            "joint_names": list(rec.joints.names) if rec.joints is not None else [],
            "task": rec.device.get("task"),
            "annotations_dir": str(rec.annotations_dir) if rec.annotations_dir else None,
            "streams_json": json.dumps([asdict(s) for s in rec.streams]),
            "device_json": json.dumps(rec.device),
            "warnings": list(rec.warnings),
        }

    def _mcap_metadata(self) -> dict[str, str]:
        rec = self.recording
        meta = {"episode": rec.episode, "source_kind": rec.kind, "source": rec.source.name}
        meta.update({f"device.{k}": str(v) for k, v in rec.device.items()})
        return meta


def add_joints(side: SideStreams, channels: mcap_streams.ChannelRegistry, joints: JointTrajectory) -> None:
    """Register ``/joints`` and queue the samples as ``foxglove.JointStates`` messages."""
    channel = channels.protobuf(mcap_streams.JOINTS_TOPIC, JointStates, {"joints": ",".join(joints.names)})

    def payload(i: int) -> bytes:
        return mcap_streams.joint_states_message(
            int(joints.timestamp_ns[i]), joints.names, joints.position[i], joints.velocity[i], joints.effort[i]
        ).SerializeToString()

    side.add(channel, joints.timestamp_ns, payload)


def joints_table(episode: str, joints: JointTrajectory) -> pa.Table:
    """The ``joints`` table rows of one episode."""
    return pa.table(
        {
            "episode": [episode] * len(joints),
            "timestamp_ns": joints.timestamp_ns,
            "position": list(joints.position),
            "velocity": list(joints.velocity),
            "effort": list(joints.effort),
        },
        schema=tables.JOINTS,
    )


class SideStreams:
    """Samples of other rates, merged into the MCAP by timestamp as frames arrive."""

    def __init__(self, writer: GroupedWriter) -> None:
        self._writer = writer
        self._streams: list[tuple[int, np.ndarray, Callable[[int], bytes]]] = []
        self._next: list[int] = []

    def add(self, channel: int, timestamps: np.ndarray, payload: Callable[[int], bytes]) -> None:
        self._streams.append((channel, timestamps, payload))
        self._next.append(0)

    def write_until(self, ns: int | None) -> None:
        """Write every sample with a timestamp at or before ``ns`` (all when ``None``)."""
        for k, (channel, stamps, payload) in enumerate(self._streams):
            i = self._next[k]
            end = len(stamps) if ns is None else int(np.searchsorted(stamps, ns, side="right"))
            for j in range(i, end):
                t = int(stamps[j])
                self._writer.add_message(channel_id=channel, log_time=t, publish_time=t, sequence=j, data=payload(j))
            self._next[k] = max(i, end)


class _HashingFile:
    """A binary file being written front to back, hashed on the way (the MCAP writer only appends)."""

    def __init__(self, file: Any) -> None:
        self._file = file
        self._hash = hashlib.sha256()
        self._at = 0

    def write(self, data: bytes) -> int:
        self._hash.update(data)
        self._at += len(data)
        return int(self._file.write(data))

    def tell(self) -> int:
        return self._at

    def flush(self) -> None:
        self._file.flush()

    def hexdigest(self) -> str:
        return self._hash.hexdigest()


class _ThreadedWriter(GroupedWriter):
    """A :class:`GroupedWriter` whose appends run in a thread of its own, in order.

    Chunk compression (zstd), CRCs and file writes release the GIL, so they overlap
    the source read and the colour encoding instead of stalling the thread that
    hands out frames. Registration waits for the appends queued before it; an error
    in the thread is raised by the next call (and by :meth:`finish`).
    """

    def __init__(self, writer: McapWriter, chunk_size: int, depth: int = 32) -> None:
        super().__init__(writer, chunk_size)
        self._box: queue.Queue[tuple[Callable[..., Any], dict[str, Any]] | None] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="rsdata-mcap-write", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._box.get()
            try:
                if item is None:
                    return
                if self._error is None:
                    item[0](**item[1])
            except BaseException as exc:  # handed to the producer, re-raised there
                self._error = exc
            finally:
                self._box.task_done()

    def _queue(self, call: Callable[..., Any], **kwargs: Any) -> None:
        self._raise()
        self._box.put((call, kwargs))

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def sync(self) -> None:
        """Wait until every queued append is written; raise the thread's error, if any."""
        self._box.join()
        self._raise()

    def register_schema(self, **kwargs: Any) -> int:
        self.sync()
        return super().register_schema(**kwargs)

    def register_channel(self, group: str = chunking.MAIN_GROUP, **kwargs: Any) -> int:
        self.sync()
        return super().register_channel(group, **kwargs)

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        self._queue(super().add_message, channel_id=channel_id, log_time=log_time, data=data,
                    publish_time=publish_time, sequence=sequence)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._queue(super().add_metadata, name=name, data=data)

    def finish(self) -> None:
        self._queue(super().finish)
        self.sync()

    def stop(self) -> None:
        """End the thread (after what is queued); safe to call twice."""
        if self._thread.is_alive():
            self._box.put(None)
            self._thread.join()


def _ready(item: Any) -> bool:
    return not isinstance(item, Future) or item.done()
