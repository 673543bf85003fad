"""Barrett WAM joint logs: JSON JointState dumps, libbarrett CSVs, ROS1 JointState bags.

Three on-disk shapes of one thing, a joint trajectory, become one
:class:`JointTrajectory`. Logs are small, so loading is eager. Timestamps are
checked by :mod:`rsdata.converters.joint_times` and repaired only when asked
(``time=TimeOptions(repair="sort"|"drop")``): a log whose time goes back (say, two
runs appended to one file) is an error that names the line, so nothing is
reordered silently. A repair is recorded in the recording's ``device`` metadata
(``time_repair``) and its warnings.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any

import numpy as np

from rsdata.converters import joint_times, profiles, ros1_chunks
from rsdata.converters.joint_times import TimeOptions
from rsdata.converters.profiles import WamLogProfile
from rsdata.converters.source import describe, source_file
from rsdata.errors import ProfileError, SourceError, no_such
from rsdata.format.layout import sanitize_episode_id
from rsdata.format.records import JointTrajectory, Recording

KIND = "wam_log"
TIME_OPTIONS = True  # takes time= (unit and repair of the log's times)
_HEAD_BYTES = 4096
_HEADER_WORDS = re.compile(r"time|joint|position|velocity|torque|effort", re.IGNORECASE)
_TIME_SCALE = joint_times.UNITS
_JOINT_STATE = "sensor_msgs/msg/JointState"
_FORMATS = {".json": "json", ".csv": "csv", ".txt": "csv", ".bag": "bag"}


@dataclass
class _Log:
    """One reader's output before validation; ``labels`` name each row in errors."""

    names: list[str] | None  # None: the file carries no joint names
    times: list[Decimal]  # exact, in ``unit``
    position: np.ndarray  # (n, j)
    velocity: np.ndarray
    effort: np.ndarray
    labels: list[str]
    source: str
    warnings: list[str] = field(default_factory=list)
    unit: str | None = None  # the file's own unit (a bag's ns); None: the profile's or the user's


def detect(path: Path) -> bool:
    """Cheap check (extension, first bytes, bag index) that ``path`` is a WAM joint log."""
    fmt = _FORMATS.get(path.suffix.lower())
    try:
        if fmt == "bag":
            return _bag_has_joint_states(path)
        if fmt is None or not path.is_file():
            return False
        with path.open("rb") as handle:
            head = handle.read(_HEAD_BYTES)
    except Exception:  # noqa: BLE001 - detection never raises
        return False
    if fmt == "json":
        return head.lstrip()[:1] in (b"[", b"{") and b'"position"' in head
    first = next((ln.strip() for ln in head.decode("utf-8", "replace").splitlines() if ln.strip()), "")
    fields = [f.strip() for f in first.split(",")]
    # time plus at least two joint columns: two-number lines are RS-RGBD label ranges, not logs
    return len(fields) > 2 and (all(_is_number(f) for f in fields) or bool(_HEADER_WORDS.search(first)))


def open_recording(path: Path, profile: str | None = None, time: TimeOptions | None = None) -> Recording:
    """Read a WAM joint log (JSON, libbarrett CSV or ROS1 bag) into a :class:`Recording`.

    ``time`` names the unit of the log's times and a repair policy (see :mod:`rsdata.converters.joint_times`).
    """
    path, time = Path(path), time or TimeOptions()
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise SourceError(f"unsupported WAM log extension {path.suffix!r} (.json, .csv, .txt, .bag)", path)
    prof = profiles.load(profile, WamLogProfile) if profile else WamLogProfile()
    if prof.format not in ("", fmt):
        raise ProfileError(f"profile {profile!r} is for {prof.format} logs, not {fmt}", prof.path)
    if fmt == "csv":
        profile, prof = _csv_profile(path, profile, prof)
    log = {"json": _read_json, "csv": _read_csv, "bag": _read_bag}[fmt](path, prof)
    joints, repair = _trajectory(path, prof, log, time)
    device = {"format": fmt, "joints": str(len(joints.names)), "log": log.source}
    warnings = list(log.warnings)
    if repair is not None:
        device["time_repair"] = json.dumps(repair, sort_keys=True)
        warnings.append(joint_times.summary(repair))
    if prof.robot or fmt != "bag":
        device["robot"] = prof.robot or "Barrett WAM"
    if profile:
        device["profile"] = str(profile)
    if len(joints) > 1:
        device["rate_hz"] = f"{1e9 / float(np.median(np.diff(joints.timestamp_ns))):.3f}"
    return Recording(source=path, kind=KIND, episode=_episode(path), joints=joints, streams=(),
                     device=device, warnings=warnings)


def _trajectory(path: Path, prof: WamLogProfile, log: _Log, time: TimeOptions
                ) -> tuple[JointTrajectory, dict[str, Any] | None]:
    """Check (or repair) times and shapes, pick joint names, and build the trajectory."""
    if not log.times:
        raise SourceError("the log holds no samples", path)
    unit = log.unit or time.unit or prof.time_unit  # a bag's stamps are ns whatever is asked
    if unit not in _TIME_SCALE:
        raise ProfileError(f"time_unit {unit!r} is not one of {', '.join(_TIME_SCALE)}", prof.path or path)
    explicit = log.unit is not None or time.unit is not None
    times = joint_times.resolve(path, log.times, log.labels, unit, explicit, time.repair)
    width = log.position.shape[1]
    chosen = list(prof.joints or log.names or [f"joint_{i + 1}" for i in range(width)])
    if len(chosen) != width:
        raise SourceError(f"{len(chosen)} joint names ({', '.join(chosen)}) for {width} joints", path)
    keep = times.keep
    trajectory = JointTrajectory(names=tuple(chosen), timestamp_ns=times.ns, position=log.position[keep],
                                 velocity=log.velocity[keep], effort=log.effort[keep], source=log.source)
    return trajectory, times.repair


def _read_json(path: Path, prof: WamLogProfile) -> _Log:
    """Read a JSON array (or ``{"samples": [...]}``) of ``{time, position, velocity, effort}``."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise SourceError(f"invalid JSON: {exc.msg}", path, f"line {exc.lineno}") from exc
    except UnicodeDecodeError as exc:
        raise SourceError(f"JSON log is not UTF-8 text: {exc.reason}", path, f"byte {exc.start}") from exc
    except RecursionError as exc:
        raise SourceError("JSON nests too deeply to be a joint log", path) from exc
    except OSError as exc:
        raise SourceError(no_such(path) if isinstance(exc, FileNotFoundError) else
                          f"cannot read JSON log: {exc.strerror or exc}", path) from exc
    samples = data.get("samples") if isinstance(data, dict) else data
    if not isinstance(samples, list):
        raise SourceError("expected a JSON array of joint samples (or an object with 'samples')", path)
    keys = [prof.time_key, prof.position_key, prof.velocity_key, prof.effort_key]
    times: list[Decimal] = []
    rows: list[list[np.ndarray]] = []
    width = 0
    for i, sample in enumerate(samples):
        where = f"sample {i}"
        if not isinstance(sample, dict) or keys[0] not in sample or not sample.get(keys[1]):
            raise SourceError(f"sample lacks {keys[0]!r} or {keys[1]!r}", path, where)
        if not isinstance(sample[keys[1]], list):
            raise SourceError(f"{keys[1]!r} is not a list of joint values", path, where)
        times.append(joint_times.parse(sample[keys[0]], path, where))
        width = width or len(sample[keys[1]])
        rows.append([_vector(sample.get(k), width, k, path, where, required=k == keys[1])
                     for k in keys[1:]])
    first = samples[0].get("name") if samples else None
    names = [str(n) for n in first] if isinstance(first, list) else None
    pos, vel, eff = (np.array([r[q] for r in rows]).reshape(len(rows), width) for q in range(3))
    return _Log(names, times, pos, vel, eff, [f"sample {i}" for i in range(len(samples))], "json")


def _vector(values: Any, width: int, key: str, path: Path, where: str, required: bool) -> np.ndarray:
    """One per-joint array of a sample; absent optional quantities become NaN."""
    if not required and (values is None or (isinstance(values, (list, tuple, np.ndarray)) and len(values) == 0)):
        return np.full(width, np.nan)
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise SourceError(f"{key!r} holds non-numeric values", path, where) from exc
    if array.shape != (width,):
        raise SourceError(f"{key!r} has {array.size} values, expected {width} (one per joint)", path, where)
    return array


def _csv_profile(path: Path, name: str | None, prof: WamLogProfile) -> tuple[str, WamLogProfile]:
    """Return the given CSV profile or the one shipped profile whose column count fits the file."""
    if prof.path is not None:
        return str(name), prof
    first = _first_data_fields(path)
    fits: dict[str, int] = {}
    for candidate in profiles.available():
        try:
            cand = profiles.load(candidate, WamLogProfile)
        except ProfileError:
            continue  # another kind's (or a broken) profile must not block this one
        if cand.format == "csv":
            fits[candidate] = _column_count(cand)
    matches = [n for n, cols in fits.items() if cols == len(first)]
    if len(matches) != 1:
        known = ", ".join(f"{n}: {c} columns" for n, c in fits.items())
        raise SourceError(f"{len(first)} columns fit {'several' if matches else 'no'} shipped profiles "
                          f"({known}); pass a profile naming the column layout", path)
    return matches[0], profiles.load(matches[0], WamLogProfile)


def _first_data_fields(path: Path) -> list[str]:
    with path.open(encoding="utf-8", errors="replace") as handle:
        for line in handle:
            fields = [f.strip() for f in line.split(",")]
            if line.strip() and _is_number(fields[0]):
                return fields
    raise SourceError("the log holds no numeric rows", path)


def _column_count(prof: WamLogProfile) -> int:
    return sum(1 if group == "time" else len(prof.joints) for group in prof.layout)


def _read_csv(path: Path, prof: WamLogProfile) -> _Log:
    """Read a libbarrett PeriodicDataLogger CSV laid out as the profile's ``layout`` says."""
    layout, width = list(prof.layout), len(prof.joints)
    if "time" not in layout or not width:
        raise ProfileError("a CSV profile needs 'joints' and a 'layout' containing 'time'", prof.path or path)
    starts, col = {}, 0
    for name in layout:
        starts[name], col = col, col + (1 if name == "time" else width)
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    times: list[Decimal] = []
    rows: list[list[float]] = []
    labels: list[str] = []
    for lineno, line in enumerate(lines, start=1):
        fields = [f.strip() for f in line.split(",")]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        where = f"line {lineno}"
        if not _is_number(fields[0]):
            if rows and _HEADER_WORDS.search(line):
                raise _second_run_error(path, lines, lineno, labels[-1], starts["time"])
            if rows:
                raise SourceError(f"non-numeric first field {fields[0][:40]!r}", path, where)
            continue  # a header line before the first row
        if len(fields) != col:
            raise SourceError(f"{len(fields)} columns, expected {col} (profile layout)", path, where)
        try:
            rows.append([float(f) for f in fields])
        except ValueError as exc:
            raise SourceError("non-numeric value in a data row", path, where) from exc
        times.append(joint_times.parse(fields[starts["time"]], path, where))
        labels.append(where)
    table = np.array(rows, dtype=np.float64).reshape(len(rows), col)

    def group(key: str) -> np.ndarray:
        name = getattr(prof, key)
        if not name:
            return np.full((len(rows), width), np.nan)
        if name not in starts or name == "time":
            raise ProfileError(f"{key} = {name!r} is not a joint group of the layout", prof.path or path)
        return table[:, starts[name]:starts[name] + width]

    return _Log(None, times, group("position"), group("velocity"), group("effort"), labels,
                "libbarrett PeriodicDataLogger csv")


def _second_run_error(path: Path, lines: list[str], header: int, last: str, time_col: int) -> SourceError:
    """Explain a header line after data rows (``last`` = "line N"): a second run appended."""
    def time_of(line: str) -> str:
        fields = line.split(",")
        return fields[time_col].strip() if len(fields) > time_col else "?"

    previous = time_of(lines[int(last.split()[1]) - 1])
    following = next(((n, ln) for n, ln in enumerate(lines[header:], start=header + 1) if ln.strip()), None)
    if following is None:
        return SourceError("second header line after the data rows; split the file there", path,
                           f"line {header}")
    lineno, line = following
    now = time_of(line)
    return SourceError(
        f"second header found at line {header} and time restarts ({previous} s at {last}, then {now} s "
        f"at line {lineno}): the file holds several runs appended together; split it at line {header} "
        "into one file per run", path, f"line {lineno}")


def _bag_has_joint_states(path: Path) -> bool:
    topics = [(c.topic, c.msgtype) for c in source_file(path).reader().connections]
    realsense = any(name.startswith("/device_0/") for name, _ in topics)
    return not realsense and any(msgtype == _JOINT_STATE for _, msgtype in topics)


def _read_bag(path: Path, prof: WamLogProfile) -> _Log:
    """Read one ``sensor_msgs/JointState`` topic of a ROS1 bag (header stamps, else bag time)."""
    try:
        reader = source_file(path).reader()
    except Exception as exc:  # the library boundary: rosbags opening the bag (index, message definitions)
        raise SourceError(f"cannot read ROS1 bag: {describe(exc)}", path, "index") from exc
    conns = [c for c in reader.connections if c.msgtype == _JOINT_STATE]
    topics = sorted({c.topic for c in conns})
    topic = prof.topic or (topics[0] if len(topics) == 1 else None)
    if topic not in topics:
        raise SourceError(f"choose a JointState topic with a profile 'topic' (found: "
                          f"{', '.join(topics) or 'none'})", path)
    msgs: list[tuple[int, Any]] = []
    it = ros1_chunks.read(reader, [c for c in conns if c.topic == topic])
    while True:
        where = f"{topic} message {len(msgs)}"
        try:
            conn, t, raw = next(it)
            msgs.append((t, reader.deserialize(raw, conn.msgtype)))
        except StopIteration:
            break
        except Exception as exc:  # the library boundary: rosbags, lz4/bz2 chunks, the deserialiser
            raise SourceError(f"cannot read ROS1 bag: {describe(exc)}", path, where) from exc
    names = list(msgs[0][1].name) if msgs else []
    times, pos, labels, warnings = [], [], [], []
    extra: dict[str, list[np.ndarray]] = {"velocity": [], "effort": []}
    for i, (bag_ns, msg) in enumerate(msgs):
        where = f"message {i}"
        if list(msg.name) != names:
            raise SourceError(f"joint names change on {topic}: {list(msg.name)} after {names}", path, where)
        stamp = int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)
        times.append(Decimal(stamp or bag_ns))
        pos.append(_vector(msg.position, len(names), "position", path, where, required=True))
        for key in extra:
            extra[key].append(np.asarray(getattr(msg, key), dtype=np.float64))
        labels.append(where)
    arrays = []
    for key, values in extra.items():
        if any(v.size not in (0, len(names)) for v in values):
            sizes = sorted({v.size for v in values})
            warnings.append(f"{topic}: {key} has {sizes} values for {len(names)} joints; stored as NaN")
            values = [np.empty(0)] * len(values)
        arrays.append(np.array([v if v.size else np.full(len(names), np.nan) for v in values]))
    shape = (len(msgs), len(names))
    pos_a, vel_a, eff_a = (np.asarray(a, dtype=np.float64).reshape(shape) for a in (pos, *arrays))
    return _Log(names or None, times, pos_a, vel_a, eff_a, labels, f"ros1 bag {topic}", warnings, unit="ns")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _episode(path: Path) -> str:
    """Episode name from the file stem: lowercase ``[a-z0-9_-]``."""
    return sanitize_episode_id(path.stem)
