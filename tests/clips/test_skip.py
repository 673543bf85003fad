"""Algorithm 1 (probabilistic temporal skipping): rule, emission, statistics, seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rsdata.clips.skip import (
    SkipSampler,
    clips_per_frame,
    expected_clips,
    gap_pmf,
    kept_count_pmf,
    kept_fraction,
    kept_positions,
    mean_gap,
    skip_clips,
)
from rsdata.clips.window import window_clips

SKIPS = (1, 3, 6, 15)


def _gaps(skip: int, runs: int, n: int) -> np.ndarray:
    return np.concatenate([np.diff(kept_positions(n, skip, seed)) for seed in range(runs)])


def test_k0_keeps_every_frame() -> None:
    sampler: SkipSampler[int] = SkipSampler(skip=0, seed=1)
    for i in range(200):
        assert sampler.keep_probability() == 1.0
        sampler.push(i)
        assert sampler.last_kept
    assert kept_positions(500, 0, seed=7).tolist() == list(range(500))


@pytest.mark.parametrize("n", [0, 29, 30, 31, 44, 45, 100, 1569])
def test_k0_equals_window_sampler_without_final_clip(n: int) -> None:
    got = skip_clips(n, 30, 15, skip=0, seed=3)
    want = window_clips(n, 30, 15, final=False)
    assert [c.tolist() for c in got] == [c.tolist() for c in want]


@pytest.mark.parametrize("skip", SKIPS)
def test_never_more_than_k_consecutive_frames_skipped(skip: int) -> None:
    for seed in range(50):
        kept = kept_positions(600, skip, seed)
        assert kept[0] <= skip  # the first frame is drawn as if one had just been kept
        gaps = np.diff(kept)
        assert gaps.min() >= 1 and gaps.max() <= skip + 1
        assert kept[-1] >= 600 - 1 - skip


def test_gap_pmf_formula() -> None:
    assert gap_pmf(0).tolist() == [1.0]
    assert np.allclose(gap_pmf(1), [1 / 2, 1 / 2])
    assert np.allclose(gap_pmf(3), [1 / 4, 3 / 8, 9 / 32, 3 / 32])
    for k in (*SKIPS, 30):
        pmf = gap_pmf(k)
        explicit = [g / (k + 1) * math.prod(1 - j / (k + 1) for j in range(1, g)) for g in range(1, k + 2)]
        assert np.allclose(pmf, explicit) and math.isclose(pmf.sum(), 1.0)
        assert math.isclose(kept_fraction(k), 1 / mean_gap(k))


@pytest.mark.parametrize("skip", SKIPS)
def test_empirical_gap_frequencies_match_formula(skip: int) -> None:
    gaps = _gaps(skip, runs=40, n=2000)
    freq = np.bincount(gaps, minlength=skip + 2)[1:] / gaps.size
    pmf = gap_pmf(skip)
    sigma = np.sqrt(pmf * (1 - pmf) / gaps.size)
    assert np.all(np.abs(freq - pmf) <= 5 * sigma + 1e-3), (freq, pmf)
    assert abs(gaps.mean() - mean_gap(skip)) < 0.03 * mean_gap(skip)


@pytest.mark.parametrize("skip", SKIPS)
def test_kept_fraction_and_clip_rate(skip: int) -> None:
    n, runs = 20_000, 10
    kept = [kept_positions(n, skip, seed).size / n for seed in range(runs)]
    assert abs(np.mean(kept) - kept_fraction(skip)) < 0.01
    clips = [len(skip_clips(n, 30, 15, skip, seed)) / n for seed in range(runs)]
    assert abs(np.mean(clips) - clips_per_frame(skip, 15)) < 0.03 * clips_per_frame(skip, 15)


@pytest.mark.parametrize("skip", (0, 3, 15))
def test_expected_clips_per_1000_frames_is_exact(skip: int) -> None:
    pmf = kept_count_pmf(1000, skip)
    assert math.isclose(pmf.sum(), 1.0)
    counts = np.array([len(skip_clips(1000, 30, 15, skip, seed)) for seed in range(300)])
    spread = max(counts.std(), 0.5) / math.sqrt(counts.size)
    assert abs(counts.mean() - expected_clips(1000, 30, 15, skip)) < 5 * spread


def test_docs_table_values_are_pinned() -> None:
    """The table in docs/sampler.md: (mean gap, kept fraction, clips/1000 long-run, expected in 1000)."""
    table = {
        0: (1.0, 1.0, 66.67, 65.00),
        1: (1.5, 0.6667, 44.44, 42.97),
        3: (2.2188, 0.4507, 30.05, 28.57),
        6: (3.0181, 0.3313, 22.09, 20.61),
        15: (4.7043, 0.2126, 14.17, 12.69),
    }
    for k, (gap, frac, rate, finite) in table.items():
        assert round(mean_gap(k), 4) == gap
        assert round(kept_fraction(k), 4) == frac
        assert round(1000 * clips_per_frame(k, 15), 2) == rate
        assert round(expected_clips(1000, 30, 15, k), 2) == finite


def test_emission_rule_first_when_full_then_every_stride() -> None:
    sampler: SkipSampler[int] = SkipSampler(length=4, stride=2, skip=3, seed=11)
    kept: list[int] = []
    emitted_at: list[int] = []
    for i in range(300):
        clip = sampler.push(i)
        if sampler.last_kept:
            kept.append(i)
        else:
            assert clip is None
        if clip is not None:
            emitted_at.append(len(kept))
            assert clip == kept[-4:]
    assert sampler.n_seen == 300 and sampler.n_kept == len(kept)
    assert emitted_at == list(range(4, len(kept) + 1, 2))


@pytest.mark.parametrize("skip", SKIPS)
def test_offline_clips_are_windows_over_kept_positions(skip: int) -> None:
    kept = kept_positions(1500, skip, seed=5)
    clips = skip_clips(1500, 30, 15, skip, seed=5)
    assert len(clips) == (kept.size - 30) // 15 + 1
    for i, clip in enumerate(clips):
        assert clip.tolist() == kept[15 * i : 15 * i + 30].tolist()


def test_online_items_are_arbitrary_objects() -> None:
    sampler: SkipSampler[str] = SkipSampler(length=3, stride=1, skip=0)
    out = [sampler.push(s) for s in "abcde"]
    assert out == [None, None, ["a", "b", "c"], ["b", "c", "d"], ["c", "d", "e"]]


def test_deterministic_under_a_seed_and_seeds_differ() -> None:
    a = skip_clips(3000, 30, 15, 6, seed=42)
    b = skip_clips(3000, 30, 15, 6, seed=42)
    c = skip_clips(3000, 30, 15, 6, seed=43)
    assert [x.tolist() for x in a] == [x.tolist() for x in b]
    assert [x.tolist() for x in a] != [x.tolist() for x in c]
    g = skip_clips(3000, 30, 15, 6, seed=np.random.default_rng(42))
    assert [x.tolist() for x in g] == [x.tolist() for x in a]


def test_reset_forgets_the_stream_and_reseeds_on_request() -> None:
    sampler: SkipSampler[int] = SkipSampler(length=5, stride=5, skip=3, seed=9)
    first = [sampler.push(i) for i in range(100)]
    sampler.reset(seed=9)
    assert sampler.n_seen == sampler.n_kept == 0 and sampler.keep_probability() == 0.25
    assert [sampler.push(i) for i in range(100)] == first
    sampler.reset()  # no reseed: the random stream goes on
    assert [sampler.push(i) for i in range(100)] != first


def test_bad_skip() -> None:
    with pytest.raises(ValueError):
        SkipSampler(skip=-1)
