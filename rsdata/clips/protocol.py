"""The thesis's skip-size evaluation protocol: train skips x eval skips x seeded runs.

Models are trained with skip sizes {0, 1, 3, 6} and each is evaluated with skip
sizes {0, 1, 3, 6, 15}, over 5 seeded runs; each (train, eval) cell reports the
mean and standard deviation of every metric over the runs. Run r uses seed
``base_seed + r`` in every cell, so a cell's runs pair up across the grid (the
same training seed is evaluated under every eval skip).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

TRAIN_SKIPS: tuple[int, ...] = (0, 1, 3, 6)
EVAL_SKIPS: tuple[int, ...] = (0, 1, 3, 6, 15)
RUNS = 5

Evaluate = Callable[[int, int, int], Mapping[str, float]]


@dataclass(frozen=True)
class ProtocolCell:
    """One evaluation: a model trained with ``train_skip`` and ``seed``, tested with ``eval_skip``."""

    train_skip: int
    eval_skip: int
    run: int
    seed: int


@dataclass(frozen=True)
class MetricSummary:
    """One metric of one (train, eval) cell over its runs; ``std`` is the sample std (ddof=1, 0 for one run)."""

    mean: float
    std: float
    runs: int


def protocol_grid(
    train_skips: Sequence[int] = TRAIN_SKIPS,
    eval_skips: Sequence[int] = EVAL_SKIPS,
    runs: int = RUNS,
    base_seed: int = 0,
) -> list[ProtocolCell]:
    """Every (train_skip, eval_skip, run, seed), train-major then eval then run."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    return [
        ProtocolCell(t, e, r, base_seed + r) for t in train_skips for e in eval_skips for r in range(runs)
    ]


def summarise(values: Sequence[float]) -> MetricSummary:
    """Mean and sample standard deviation of one metric's runs."""
    a = np.asarray(values, dtype=float)
    std = float(a.std(ddof=1)) if a.size > 1 else 0.0
    return MetricSummary(float(a.mean()), std, int(a.size))


def run_protocol(
    evaluate: Evaluate,
    train_skips: Sequence[int] = TRAIN_SKIPS,
    eval_skips: Sequence[int] = EVAL_SKIPS,
    runs: int = RUNS,
    base_seed: int = 0,
) -> dict[tuple[int, int], dict[str, MetricSummary]]:
    """Call ``evaluate(train_skip, eval_skip, seed)`` over the grid; summaries per (train, eval) cell.

    Every call of a cell must return the same metric names. ``evaluate`` is called
    in :func:`protocol_grid` order; one that trains should cache by (train_skip, seed).
    """
    collected: dict[tuple[int, int], dict[str, list[float]]] = {}
    for cell in protocol_grid(train_skips, eval_skips, runs, base_seed):
        metrics = evaluate(cell.train_skip, cell.eval_skip, cell.seed)
        bucket = collected.setdefault((cell.train_skip, cell.eval_skip), {})
        if bucket and set(bucket) != set(metrics):
            raise ValueError(f"cell {cell}: metrics {sorted(metrics)} differ from {sorted(bucket)}")
        for name, value in metrics.items():
            bucket.setdefault(name, []).append(float(value))
    return {key: {name: summarise(v) for name, v in bucket.items()} for key, bucket in collected.items()}


def format_table(results: Mapping[tuple[int, int], Mapping[str, MetricSummary]], metric: str) -> str:
    """A Markdown table of one metric: rows train skip, columns eval skip, ``mean ± std``."""
    trains = sorted({t for t, _ in results})
    evals = sorted({e for _, e in results})
    lines = ["| train \\ eval | " + " | ".join(f"K={e}" for e in evals) + " |"]
    lines.append("|" + "---|" * (len(evals) + 1))
    for t in trains:
        cells = []
        for e in evals:
            s = results.get((t, e), {}).get(metric)
            cells.append("" if s is None else f"{s.mean:.3f} ± {s.std:.3f}")
        lines.append(f"| K={t} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
