"""Timestamp alignment: dropped-frame gaps, colour-depth pairing, joints at frame times.

Streams keep their own rates on disk; these functions relate them by time.
"""

from __future__ import annotations

import numpy as np


def gaps_before(timestamps_ns: np.ndarray, counters: np.ndarray | None, fps: float | None) -> np.ndarray:
    """Frames the device dropped before each frame (0 for the first).

    The device frame counter is trusted when every step is positive; otherwise the
    gap is estimated from the timestamp step and the nominal rate.
    """
    n = len(timestamps_ns)
    gaps = np.zeros(n, dtype=np.int32)
    if n < 2:
        return gaps
    if counters is not None and not np.any(counters < 0):
        steps = np.diff(counters)
        if np.all(steps > 0):
            gaps[1:] = (steps - 1).astype(np.int32)
            return gaps
    if fps:
        period = 1e9 / fps
        steps = np.diff(timestamps_ns).astype(np.float64) / period
        gaps[1:] = np.maximum(np.rint(steps) - 1, 0).astype(np.int32)
    return gaps


def pair_nearest(a_ns: np.ndarray, b_ns: np.ndarray, tolerance_ns: int) -> np.ndarray:
    """Index into ``b`` of the frame nearest each frame of ``a`` within tolerance, else -1."""
    out = np.full(len(a_ns), -1, dtype=np.int64)
    if len(a_ns) == 0 or len(b_ns) == 0:
        return out
    right = np.clip(np.searchsorted(b_ns, a_ns), 0, len(b_ns) - 1)
    left = np.clip(right - 1, 0, len(b_ns) - 1)
    pick = np.where(np.abs(b_ns[left] - a_ns) <= np.abs(b_ns[right] - a_ns), left, right)
    close = np.abs(b_ns[pick] - a_ns) <= tolerance_ns
    out[close] = pick[close]
    return out


def pairing_tolerance_ns(*fps: float | None) -> int:
    """Half the shortest frame period of the streams (33 ms at 30 fps → 16.7 ms)."""
    rates = [f for f in fps if f]
    return int(0.5e9 / max(rates)) if rates else 16_666_666


def interpolate_at(sample_ns: np.ndarray, values: np.ndarray, query_ns: np.ndarray) -> np.ndarray:
    """Linearly interpolate per-column ``values`` sampled at ``sample_ns`` to ``query_ns``.

    Queries outside the sampled interval are NaN: no extrapolation.
    """
    out = np.full((len(query_ns), values.shape[1]), np.nan)
    if len(sample_ns) == 0:
        return out
    inside = (query_ns >= sample_ns[0]) & (query_ns <= sample_ns[-1])
    t = sample_ns.astype(np.float64)
    for j in range(values.shape[1]):
        out[inside, j] = np.interp(query_ns[inside].astype(np.float64), t, values[:, j])
    return out
