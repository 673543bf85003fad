"""Clips of a dataset's episodes: which episodes a split holds, their frame rows, the clip index.

Shared by ``ClipDataset`` (which decodes) and ``rsdata clips`` (which only lists),
so both see exactly the same clips. No torch here.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rsdata.annotations.attach import primary_stream
from rsdata.clips.index import Clip, build_index, from_frames_table
from rsdata.dataset import Dataset
from rsdata.errors import DatasetError


def clips_of(tables: dict[str, dict[str, Any]], sampler: str, epoch: int = 0, **params: Any) -> list[Clip]:
    """The clip index over ``frames_tables`` output; clips take their last frame's command."""
    frames = [f for t in tables.values() for f in from_frames_table(t["rows"], t["stream"], label="command")]
    return build_index(frames, sampler=sampler, epoch=epoch, **params)  # type: ignore[arg-type]


def dataset_clips(root: str | Path, split: str | None = None, sampler: str | None = None, **params: Any) -> list[Clip]:
    """Every clip of ``split`` (see :func:`rsdata.clips.index.build_index` for ``params``)."""
    ds = Dataset(root)
    chosen = sampler or ("skip" if params.get("skip") else "window")
    return clips_of(frames_tables(ds, split_episodes(ds, split)), chosen, **params)


def split_episodes(ds: Dataset, split: str | None) -> list[str]:
    """Episode ids of a split written by ``rsdata splits`` (every episode when None)."""
    if split is None:
        return ds.episode_ids
    entry = ds.manifest.splits.get(split)
    if entry is None:
        known = ", ".join(sorted(ds.manifest.splits)) or "none (run `rsdata splits all DATASET`)"
        raise DatasetError(f"no split {split!r} in the dataset (splits: {known})", ds.path)
    return list(entry["episodes"])


def frames_tables(ds: Dataset, episodes: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per episode: its primary stream, the stream's frame rows, and colour → depth pairing."""
    out = {}
    for episode in episodes:
        ep = ds.episode(episode)
        try:
            stream = primary_stream(ep)
        except DatasetError:
            continue  # an arm-only episode has no clips
        rows = ep.stream_frames(stream)
        paired = rows[rows["pair_index"].notna()]
        pairs = dict(zip(paired["frame_index"].astype(int), paired["pair_index"].astype(int), strict=True))
        out[episode] = {"stream": stream, "rows": rows.reset_index(drop=True), "pairs": pairs}
    return out
