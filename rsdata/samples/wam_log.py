"""Synthetic Barrett WAM joint logs for demos and tests.

Smooth sinusoidal trajectories inside the WAM's joint limits, with velocity as the
exact derivative and a plausible effort (gravity-like load + viscous friction +
a little noise), written in the same on-disk shapes the ``wam_log`` converter
reads: a JSON JointState dump and a libbarrett PeriodicDataLogger CSV.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# Barrett WAM 7-DoF joint limits in radians (lower, upper).
WAM_LIMITS: tuple[tuple[float, float], ...] = (
    (-2.6, 2.6), (-2.0, 2.0), (-2.8, 2.8), (-0.9, 3.1), (-4.76, 1.24), (-1.6, 1.6), (-3.0, 3.0),
)
# Peak gravity-like torque per joint (N m), roughly the WAM's shoulder-to-wrist range.
_GRAVITY_NM = (0.0, 20.0, 2.0, 8.0, 0.5, 0.8, 0.05)
_DAMPING = (1.5, 1.5, 0.8, 0.8, 0.2, 0.2, 0.05)
START_S = 1_700_000_000.0


def trajectory(t: np.ndarray, joints: int = 7, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Position, velocity, acceleration and effort ``(n, joints)`` at times ``t`` (seconds)."""
    rng = np.random.default_rng(seed)
    limits = np.array(WAM_LIMITS[:joints])
    centre, half = limits.mean(axis=1), (limits[:, 1] - limits[:, 0]) / 2
    amp = half * rng.uniform(0.1, 0.3, joints)
    omega = 2 * np.pi * rng.uniform(0.1, 0.5, joints)
    phase = rng.uniform(0, 2 * np.pi, joints)
    arg = np.outer(t - t[0], omega) + phase
    pos = centre + amp * np.sin(arg)
    vel = amp * omega * np.cos(arg)
    acc = -amp * omega**2 * np.sin(arg)
    gravity = np.array(_GRAVITY_NM[:joints]) * np.sin(pos)
    effort = gravity + np.array(_DAMPING[:joints]) * vel + rng.normal(0, 0.02, pos.shape)
    return pos, vel, acc, effort


def write_wam_json(path: Path, n: int = 500, rate_hz: float = 250.0, start_s: float = START_S,
                   seed: int = 0) -> Path:
    """Write ``n`` 7-joint samples as a JSON array of ``{time, position, velocity, effort}``."""
    rng = np.random.default_rng(seed + 1)
    period = 1.0 / rate_hz
    # Real dumps jitter by a few percent around the nominal period; keep it strictly increasing.
    t = start_s + np.cumsum(np.r_[0.0, period * (1 + rng.uniform(-0.04, 0.04, n - 1))])[:n]
    t = np.round(t, 6)
    pos, vel, _, eff = trajectory(t, 7, seed)
    samples = [
        {"time": float(t[i]), "position": pos[i].tolist(), "velocity": vel[i].tolist(),
         "effort": eff[i].tolist()}
        for i in range(n)
    ]
    path = Path(path)
    path.write_text(json.dumps(samples), encoding="utf-8")
    return path


def write_barrett_csv(path: Path, n: int = 1000, joints: int = 4, rate_hz: float = 500.0,
                      header: bool = False, seed: int = 0) -> Path:
    """Write a PeriodicDataLogger CSV in the layout of ``barrett_logger_wam{joints}``.

    Four joints give the 29-column ``tuple<double, jp, jv, ja, jp, jv, jt, jt>``
    layout (reference and real states, two torques); seven joints the generic
    ``tuple<double, jp, jv, jt>``. Time is relative seconds starting one period in.
    """
    if not 1 <= joints <= len(WAM_LIMITS):
        raise ValueError(f"joints must be 1..{len(WAM_LIMITS)}, not {joints}")
    t = np.round(np.arange(1, n + 1) / rate_hz, 6)
    pos, vel, acc, eff = trajectory(t, joints, seed)
    rng = np.random.default_rng(seed + 2)
    groups: dict[str, np.ndarray] = {
        "time": t[:, None], "position": pos, "velocity": vel, "torque": eff,
        "ref_position": pos + rng.normal(0, 1e-3, pos.shape),
        "ref_velocity": vel, "ref_acceleration": acc,
        "real_position": pos, "real_velocity": vel,
        "torque_command": eff, "torque_with_gravity": eff + np.array(_GRAVITY_NM[:joints]) * 0.5,
    }
    layout = _LAYOUTS.get(joints, _LAYOUTS[7])
    table = np.hstack([groups[g] for g in layout])
    path = Path(path)
    with path.open("w", encoding="utf-8") as handle:
        if header:
            handle.write(", ".join(layout) + "\n")
        for row in table:
            handle.write(",".join(f"{v:.10g}" for v in row) + "\n")
    return path


# Column groups per joint count; these match converters/barrett_logger_wam{4,7}.toml.
_LAYOUTS: dict[int, tuple[str, ...]] = {
    4: ("time", "ref_position", "ref_velocity", "ref_acceleration", "real_position", "real_velocity",
        "torque_command", "torque_with_gravity"),
    7: ("time", "position", "velocity", "torque"),
}
