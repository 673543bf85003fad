"""``rsdata clips DATASET``."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import typer


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""
    app.command(
        "clips",
        help=(
            "Print the clip index (the clips ClipDataset serves), for inspection and for other frameworks.\n\n"
            "Example: rsdata clips rsdata-demo/dataset --length 30 --stride 15 --skip 3 --seed 0 --json"
        ),
    )(clips_command)


def clips_command(
    dataset: Path = typer.Argument(..., help="Dataset folder."),
    split: str = typer.Option(None, "--split", help="A split written by `rsdata splits` (default: every episode)."),
    clip_len: int = typer.Option(30, "--length", min=1, help="Frames per clip."),
    stride: int = typer.Option(15, "--stride", min=1, help="New clip every this many (kept) frames."),
    skip: int = typer.Option(0, "--skip", min=0, help="Algorithm 1's K: at most K consecutive frames skipped (0: window)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the skip sampler."),
    gap_policy: str = typer.Option("drop", "--gaps", help="Clips over a dropped frame: drop, pad or allow."),
    sampler: str = typer.Option(
        None, "--sampler", help="window, skip (default when --skip > 0) or segments (one clip per command, IIT-V2C)."
    ),
    unlabelled: bool = typer.Option(False, "--unlabelled", help="Keep clips whose last frame has no label."),
    as_json: bool = typer.Option(False, "--json", help="Print the clips as JSON."),
    skip_damaged: bool = typer.Option(
        False, "--skip-damaged", help="Leave out (with a warning) an episode whose table is damaged, instead of failing."
    ),
) -> None:
    from rsdata.cli.common import fail, safe_text
    from rsdata.clips.episodes import dataset_clips
    from rsdata.clips.index import GAP_POLICIES
    from rsdata.dataset.reader import on_damaged

    if gap_policy not in GAP_POLICIES:
        fail(f"--gaps must be one of {', '.join(GAP_POLICIES)}, not {gap_policy!r}", 2)
    if sampler not in (None, "window", "skip", "segments"):
        fail(f"--sampler must be window, skip or segments, not {sampler!r}", 2)
    with on_damaged(lambda w: typer.echo(f"warning: {safe_text(str(w))}", err=True)):
        clips = dataset_clips(
            dataset, split, sampler, skip_damaged=skip_damaged, length=clip_len, stride=stride, skip=skip, seed=seed,
            gap_policy=gap_policy, keep_unlabelled=unlabelled,
        )
    rows = _rows(dataset, clips)
    if as_json:  # one clip at a time: the printed list is not held in memory
        typer.echo("[", nl=False)
        for n, row in enumerate(rows):
            typer.echo(("," if n else "") + json.dumps(row), nl=False)
        typer.echo("]")
        return
    from rich.table import Table

    from rsdata.cli.common import make_console, user

    shown, total = [], 0
    for total, r in enumerate(rows, 1):
        if total <= 50:
            shown.append(r)
    table = Table("episode", "frames", "label", title=f"{total} clips")
    for r in shown:
        frames = [f for f in r["frames"] if f >= 0]
        table.add_row(user(r["episode"]), f"{frames[0]}..{frames[-1]} ({len(r['frames'])})", user(r["label"] or "-"))
    make_console().print(table)
    if total > 50:
        typer.echo(f"… {total - 50} more (--json lists all)")
    if not total:
        typer.echo(f"no clips: episodes shorter than {clip_len} frames, clips over dropped frames (--gaps pad or allow), "
                   "or unlabelled frames (--unlabelled) leave none")


def _rows(dataset: Path, clips: list[Any]) -> Iterator[dict[str, Any]]:
    """The printed form of each clip; frame numbers (as labels use them) are looked up one episode at a time."""
    from rsdata.dataset import Dataset
    from rsdata.dataset.segments import frame_numbers, primary_stream

    ds, name, counters = Dataset(dataset), None, {}
    for c in clips:
        if c.episode != name:  # clips come episode by episode
            name, ep = c.episode, ds.episode(c.episode)
            rows_ = ep.stream_frames(primary_stream(ep))
            counters = dict(zip(rows_["frame_index"].astype(int), frame_numbers(rows_).tolist(), strict=True))
        yield {
            "episode": c.episode,
            "frames": c.positions.tolist(),
            "frame_numbers": [counters.get(p, -1) if p >= 0 else -1 for p in c.positions.tolist()],
            "timestamps": c.timestamps.tolist(),
            "label": c.label,
            "padded": c.padded.tolist() if c.padded.any() else [],
            "after_drop": bool(c.has_gap),
        }
