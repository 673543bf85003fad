"""The gap-aware clip index (and the skip-size evaluation protocol helper)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from rsdata.clips.index import (
    Clip,
    EpisodeFrames,
    build_index,
    episode_clips,
    episode_seed,
    from_frames_table,
    missing_before,
)
from rsdata.clips.protocol import EVAL_SKIPS, TRAIN_SKIPS, format_table, protocol_grid, run_protocol
from rsdata.clips.skip import skip_clips
from rsdata.clips.window import window_clips

PERIOD = 33_333_333  # 30 fps


def episode(
    name: str = "ep",
    n: int = 100,
    drops: dict[int, int] | None = None,
    labels: object = "pour",
    flag: bool = True,
) -> EpisodeFrames:
    """``n`` frames at 30 fps; ``drops`` maps a frame to the frames lost before it (timestamps jump too)."""
    ts = np.arange(n, dtype=np.int64) * PERIOD
    gap = np.zeros(n, dtype=np.int64)
    for at, lost in (drops or {}).items():
        ts[at:] += lost * PERIOD
        gap[at] = lost if flag else 0
    lab = [labels] * n if labels is None or isinstance(labels, str) else list(labels)  # type: ignore[call-overload]
    return EpisodeFrames(name, np.arange(n), ts, gap, lab)


def spans(clips: list[Clip]) -> list[tuple[int, int]]:
    return [(c.start, c.end) for c in clips]


def test_window_index_matches_the_window_sampler() -> None:
    clips = build_index([episode(n=1569)])
    assert len(clips) == 104
    assert [c.positions.tolist() for c in clips] == [w.tolist() for w in window_clips(1569)]
    c = clips[0]
    assert c.episode == "ep" and c.label == "pour" and c.timestamps[1] - c.timestamps[0] == PERIOD
    assert not c.gaps.any() and not c.padded.any() and not c.has_gap
    assert build_index([episode(n=29)]) == []  # short streams give no clip


def test_clip_arrays_are_read_only() -> None:
    clip = build_index([episode()])[0]
    for a in (clip.positions, clip.timestamps, clip.gaps, clip.padded):
        with pytest.raises(ValueError):
            a[0] = a[0]


def test_label_is_taken_from_the_last_frame() -> None:
    ep = episode(n=60, labels=["reach"] * 40 + ["grasp"] * 20)
    clips = build_index([ep])
    assert spans(clips) == [(0, 29), (15, 44), (30, 59)]
    assert [c.label for c in clips] == ["reach", "grasp", "grasp"]


def test_unlabelled_clips_are_dropped_unless_kept() -> None:
    ep = episode(n=60, labels=[None] * 30 + [float("nan")] * 15 + ["grasp"] * 15)
    assert spans(build_index([ep])) == [(30, 59)]
    kept = build_index([ep], keep_unlabelled=True)
    assert [c.label for c in kept] == [None, None, "grasp"]
    no_labels = EpisodeFrames("x", np.arange(60), np.arange(60) * PERIOD, np.zeros(60))
    assert build_index([no_labels]) == [] and len(build_index([no_labels], keep_unlabelled=True)) == 3


def test_missing_before_reads_gap_before_and_timestamps() -> None:
    ts = np.array([0, 10, 20, 30, 44, 60, 90, 100])
    gap = np.array([5, 0, 0, 0, 0, 0, 0, 2])
    # step 14 <= 1.5*10: none; step 16 > 15: one; step 30: two; frame 0: outside every clip
    assert missing_before(ts, gap).tolist() == [0, 0, 0, 0, 0, 1, 2, 2]


def test_drop_policy_discards_clips_spanning_a_drop() -> None:
    ep = episode(drops={50: 3})
    assert spans(build_index([ep], gap_policy="drop")) == [(0, 29), (15, 44), (60, 89), (70, 99)]
    at_start = episode(drops={45: 3})  # the drop is before the first frame of clip 45..74: not inside it
    assert (45, 74) in spans(build_index([at_start], gap_policy="drop"))


def test_timestamp_step_alone_counts_as_a_drop() -> None:
    ep = episode(drops={50: 3}, flag=False)
    assert spans(build_index([ep], gap_policy="drop")) == [(0, 29), (15, 44), (60, 89), (70, 99)]
    ts = np.arange(100, dtype=np.int64) * PERIOD
    ts[50:] += int(0.4 * PERIOD)  # a 1.4x step: jitter, not a drop
    jitter = EpisodeFrames("j", np.arange(100), ts, np.zeros(100), ["a"] * 100)
    assert len(build_index([jitter], gap_policy="drop")) == 6


def test_allow_policy_keeps_and_flags() -> None:
    clips = build_index([episode(drops={50: 3})], gap_policy="allow")
    assert len(clips) == 6
    flagged = [c for c in clips if c.has_gap]
    assert spans(flagged) == [(30, 59), (45, 74)]
    for c in flagged:
        assert c.gaps.sum() == 1 and c.positions[c.gaps].tolist() == [50] and not c.padded.any()


def test_pad_policy_covers_n_time_steps() -> None:
    clips = build_index([episode(drops={50: 3})], gap_policy="pad")
    assert all(c.positions.size == 30 for c in clips)
    padded = [c for c in clips if c.padded.any()]
    assert padded
    for c in padded:
        assert c.padded.sum() == 3 and (c.positions[c.padded] == -1).all()
        assert (c.positions[~c.padded] >= 0).all()
        assert np.all(np.diff(c.timestamps) > 0)
        assert np.allclose(np.diff(c.timestamps), PERIOD, atol=1)  # pads sit on the missing frames' times
        i = int(np.flatnonzero(c.gaps)[0])
        assert c.positions[i] == 50 and c.padded[i - 1]
    # 100 frames + 3 pads = 103 time steps: windows at 0, 15, ..., 60 and the final one at 73
    assert len(clips) == 6 and clips[-1].end == 99


def test_pad_policy_discards_mostly_padded_clips() -> None:
    ep = episode(n=100, drops={50: 40})
    clips = build_index([ep], gap_policy="pad")
    assert all(c.padded.mean() <= 0.5 for c in clips)
    assert len(build_index([ep], gap_policy="pad", max_pad=1.0)) > len(clips)


def test_skip_index_matches_skip_sampler_with_per_episode_seed() -> None:
    ep = episode("a", n=600)
    clips = build_index([ep], sampler="skip", skip=3, seed=7)
    want = skip_clips(600, 30, 15, 3, episode_seed(7, "a"))
    assert [c.positions.tolist() for c in clips] == [w.tolist() for w in want]


def test_skip_k0_index_equals_window_without_final() -> None:
    ep = episode(n=331)
    skip = build_index([ep], sampler="skip", skip=0, seed=1)
    win = build_index([ep], sampler="window", final=False)
    assert [c.positions.tolist() for c in skip] == [c.positions.tolist() for c in win]


def test_episode_order_does_not_change_clips_and_epochs_reshuffle() -> None:
    eps = [episode(name, n=500) for name in ("a", "b", "c")]

    def by_episode(clips: list[Clip]) -> dict[str, list[list[int]]]:
        out: dict[str, list[list[int]]] = {}
        for c in clips:
            out.setdefault(c.episode, []).append(c.positions.tolist())
        return out

    fwd = by_episode(build_index(eps, sampler="skip", skip=6, seed=3))
    rev = by_episode(build_index(eps[::-1], sampler="skip", skip=6, seed=3))
    assert fwd == rev
    assert fwd["a"] != fwd["b"]  # same length, different episode id: different draws
    assert by_episode(build_index(eps, sampler="skip", skip=6, seed=3, epoch=0)) == fwd
    assert by_episode(build_index(eps, sampler="skip", skip=6, seed=3, epoch=1)) != fwd
    assert by_episode(build_index(eps, sampler="skip", skip=6, seed=4)) != fwd
    assert episode_seed(3, "a", 1) == episode_seed(3, "a", 1) != episode_seed(3, "a", 2)


def test_frame_index_values_are_reported() -> None:
    ep = EpisodeFrames("e", np.arange(40) + 0, np.arange(40) * PERIOD, np.zeros(40), ["x"] * 40)
    assert build_index([ep], length=10, stride=10)[-1].positions.tolist() == list(range(30, 40))


def test_bad_arguments() -> None:
    ep = episode()
    with pytest.raises(ValueError):
        build_index([ep], gap_policy="skip")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        build_index([ep], sampler="random")  # type: ignore[arg-type]
    bad = EpisodeFrames("b", np.arange(10), np.arange(9), np.zeros(10))
    with pytest.raises(ValueError):
        episode_clips(bad)


def test_from_frames_table() -> None:
    rows = []
    for ep in ("e2", "e1"):
        for stream in ("depth", "color"):
            for i in reversed(range(40)):
                rows.append(
                    {
                        "episode": ep,
                        "stream": stream,
                        "frame_index": i,
                        "timestamp_ns": i * PERIOD,
                        "gap_before": 2 if i == 35 else 0,
                        "action": None if i < 20 else "pour",
                    }
                )
    eps = from_frames_table(pd.DataFrame(rows))
    assert [e.episode for e in eps] == ["e1", "e2"]
    assert eps[0].frame_index.tolist() == list(range(40)) and eps[0].gap_before[35] == 2
    clips = build_index(eps, length=10, stride=10, gap_policy="allow")
    assert spans(clips) == [(20, 29), (30, 39)] * 2 and clips[1].has_gap
    assert from_frames_table(pd.DataFrame(rows), label=None)[0].labels is None


# -- the evaluation protocol ---------------------------------------------------------------


def test_protocol_grid() -> None:
    grid = protocol_grid()
    assert len(grid) == len(TRAIN_SKIPS) * len(EVAL_SKIPS) * 5 == 100
    assert TRAIN_SKIPS == (0, 1, 3, 6) and EVAL_SKIPS == (0, 1, 3, 6, 15)
    assert len({(c.train_skip, c.eval_skip, c.run) for c in grid}) == 100
    assert all(c.seed == c.run for c in grid)
    assert {c.seed for c in protocol_grid(base_seed=100)} == set(range(100, 105))
    with pytest.raises(ValueError):
        protocol_grid(runs=0)


def test_run_protocol_aggregates_mean_and_std() -> None:
    calls: list[tuple[int, int, int]] = []

    def evaluate(train_skip: int, eval_skip: int, seed: int) -> dict[str, float]:
        calls.append((train_skip, eval_skip, seed))
        return {"acc": 10 * train_skip + eval_skip + seed, "loss": 1.0}

    results = run_protocol(evaluate)
    assert len(calls) == 100 and set(results) == {(t, e) for t in TRAIN_SKIPS for e in EVAL_SKIPS}
    acc = results[(3, 15)]["acc"]
    assert acc.mean == 30 + 15 + 2 and math.isclose(acc.std, math.sqrt(2.5)) and acc.runs == 5
    assert results[(0, 0)]["loss"].std == 0.0
    single = run_protocol(evaluate, train_skips=[0], eval_skips=[1], runs=1)
    assert single[(0, 1)]["acc"].std == 0.0
    table = format_table(results, "acc")
    assert "| K=6 |" in table and "K=15" in table and "62.000 ± 1.581" in table


def test_run_protocol_rejects_inconsistent_metrics() -> None:
    def evaluate(train_skip: int, eval_skip: int, seed: int) -> dict[str, float]:
        return {"acc": 1.0} if seed == 0 else {"f1": 1.0}

    with pytest.raises(ValueError):
        run_protocol(evaluate, train_skips=[0], eval_skips=[0], runs=2)
