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
