"""The deterministic window sampler: N=30, L=15, one forced final clip."""

from __future__ import annotations

import numpy as np
import pytest

from rsdata.clips.window import window_clips, window_count, window_starts


def test_worked_example_1569_frames_gives_104_clips() -> None:
    clips = window_clips(1569)
    assert len(clips) == 104
    assert clips[0].tolist() == list(range(30))
    assert clips[1].tolist() == list(range(15, 45))
    assert clips[102].tolist() == list(range(1530, 1560))  # last regular window ends at 1559
    assert clips[-1].tolist() == list(range(1539, 1569))  # the forced final clip
    assert window_starts(1569)[:3] == [0, 15, 30]


def test_without_final_clip_only_regular_windows() -> None:
    assert len(window_clips(1569, final=False)) == 103
    assert window_starts(1569, final=False)[-1] == 1530


@pytest.mark.parametrize(
    ("n", "starts"), [(30, [0]), (31, [0, 1]), (45, [0, 15]), (46, [0, 15, 16]), (60, [0, 15, 30])]
)
def test_final_clip_only_when_last_window_misses_the_last_frame(n: int, starts: list[int]) -> None:
    assert window_starts(n) == starts


@pytest.mark.parametrize("n", [0, 1, 29])
def test_streams_shorter_than_a_clip_give_no_clip(n: int) -> None:
    assert window_clips(n) == []
    assert window_count(n) == 0


def test_clips_are_contiguous_in_bounds_and_cover_the_tail() -> None:
    for n in range(30, 400, 7):
        clips = window_clips(n)
        for clip in clips:
            assert clip.dtype == np.int64 and clip.size == 30
            assert np.all(np.diff(clip) == 1) and clip[0] >= 0 and clip[-1] < n
        assert clips[-1][-1] == n - 1
        starts = [int(c[0]) for c in clips]
        assert starts == sorted(set(starts))


@pytest.mark.parametrize(("length", "stride"), [(30, 15), (16, 8), (10, 10), (5, 7), (1, 1)])
def test_count_matches_clips(length: int, stride: int) -> None:
    for n in range(200):
        for final in (True, False):
            assert window_count(n, length, stride, final) == len(window_clips(n, length, stride, final))


@pytest.mark.parametrize(("length", "stride"), [(0, 15), (30, 0), (-1, 1)])
def test_bad_arguments(length: int, stride: int) -> None:
    with pytest.raises(ValueError):
        window_starts(100, length, stride)
