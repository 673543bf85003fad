"""Where things live inside a dataset folder.

::

    DATASET/
      manifest.json              the commit point: only episodes listed here exist
      .lock                      held while an ingest writes
      episodes/
        <episode>.r<rev>/        one folder per committed episode revision
          streams.mcap           sensor streams (Foxglove schemas)
          episode.parquet        one row: the episode's metadata
          frames.parquet         one row per camera frame
          joints.parquet         arm joint samples (if any)
          imu.parquet            IMU samples (if any)
          segments.parquet       labelled frame ranges (if labelled)
        .tmp-<episode>-<token>/  an episode being written (ignored by readers, removed by the next writer)

rsdata deletes only folders of exactly these two names that hold its marker file
(:data:`MADE_MARKER`, written when it creates a temp folder or retires a
superseded revision) and that the manifest does not list; see docs/format.md, "Safety".
"""

from __future__ import annotations

import re
from pathlib import Path

MANIFEST = "manifest.json"
LOCK = ".lock"
EPISODES = "episodes"
MCAP = "streams.mcap"
TABLE_FILES = {
    "episode": "episode.parquet",
    "frames": "frames.parquet",
    "joints": "joints.parquet",
    "imu": "imu.parquet",
    "segments": "segments.parquet",
}
TMP_PREFIX = ".tmp-"
MADE_MARKER = ".rsdata-made"  # in a folder rsdata made and may delete once the manifest does not list it
SCRATCH = ".scratch"  # inside an episode being written: what a converter keeps until its frames are done
TOKEN_LENGTH = 8  # hex digits of a temp folder's token

_ID = r"[a-z0-9][a-z0-9_\-]*"
EPISODE_ID = re.compile(_ID)
REVISION_DIR = re.compile(rf"(?P<episode>{_ID})\.r(?P<revision>[1-9][0-9]*)")
TEMP_DIR = re.compile(rf"{re.escape(TMP_PREFIX)}(?P<episode>{_ID})-(?P<token>[0-9a-f]{{{TOKEN_LENGTH}}})")


def sanitize_episode_id(name: str) -> str:
    """Turn a file or folder name into a valid episode id."""
    cleaned = re.sub(r"[^a-z0-9_\-]+", "_", name.lower()).strip("_-")
    return cleaned or "episode"


def episode_dir_name(episode: str, revision: int) -> str:
    """Folder name of one revision of an episode."""
    return f"{episode}.r{revision}"


def temp_dir_name(episode: str, token: str) -> str:
    """Folder name of an episode while it is being written."""
    return f"{TMP_PREFIX}{episode}-{token}"


def episodes_root(dataset: Path) -> Path:
    """The folder that holds the episode folders."""
    return dataset / EPISODES


def is_episode_id(name: str) -> bool:
    """Whether ``name`` is an id :func:`sanitize_episode_id` could give (so it is one plain path component)."""
    return EPISODE_ID.fullmatch(name) is not None


def revision_dir_episode(name: str) -> tuple[str, int] | None:
    """``(episode, revision)`` of a folder named exactly like a committed revision, else ``None``."""
    m = REVISION_DIR.fullmatch(name)
    return (m["episode"], int(m["revision"])) if m else None


def temp_dir_episode(name: str) -> str | None:
    """The episode of a folder named exactly like a temp folder (``.tmp-<episode>-<8 hex>``), else ``None``."""
    m = TEMP_DIR.fullmatch(name)
    return m["episode"] if m else None


def is_plain_name(name: str) -> bool:
    """Whether ``name`` is one ordinary path component (no separator, not ``.``/``..``, no NUL)."""
    return bool(name) and name not in (".", "..") and not any(c in name for c in "/\\\0")
