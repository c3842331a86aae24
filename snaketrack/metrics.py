"""The paper's tracking metrics (section 3.3, Table 2) as pure functions on per-step arrays.

- d(n): distance (m) from the head to the target at step n;
- phi(n): absolute bearing error (rad), the angle between the head's heading and the direction from the
  head to the target (docs/reference.md section 4: what the paper's phi_t is meant to measure);
- ATE = (1/N) sum_n (|d(n) - d_t| / d_t) * (phi(n) / phi_max), d_t = 4 m, phi_max = 60 deg (equation 2);
- Table 2: mean, std, min and max of d(n).

All arrays have shape (N,), one entry per control step.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from snaketrack.task import TASK

DESIRED_DISTANCE = TASK.desired_distance_m
"""d_t (m)."""
PHI_MAX = TASK.phi_max_rad
"""phi_max (rad) of equation 2."""


def distances(head_xy: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """d(n) (m): shapes (N, 2), (N, 2) in m -> (N,)."""
    return np.linalg.norm(np.asarray(target_xy, float) - np.asarray(head_xy, float), axis=-1)


def bearing_errors(head_xy: np.ndarray, heading: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """phi(n) (rad, in [0, pi]): head (N, 2) m, heading (N,) rad, target (N, 2) m -> (N,)."""
    delta = np.asarray(target_xy, float) - np.asarray(head_xy, float)
    direction = np.arctan2(delta[:, 1], delta[:, 0])
    wrapped = (direction - np.asarray(heading, float) + math.pi) % (2 * math.pi) - math.pi
    return np.abs(wrapped)


def step_errors(
    distance: np.ndarray, phi: np.ndarray, d_t: float = DESIRED_DISTANCE, phi_max: float = PHI_MAX
) -> np.ndarray:
    """Per-step term of equation 2: (|d - d_t| / d_t) * (phi / phi_max). Shapes (N,), (N,) -> (N,).

    Args:
        distance: d(n) in m.
        phi: |bearing error| in rad (the sign is dropped here if given).
    """
    d = np.asarray(distance, float)
    p = np.abs(np.asarray(phi, float))
    if d.shape != p.shape:
        raise ValueError(f"distance and phi must have the same shape, got {d.shape} and {p.shape}")
    return np.abs(d - d_t) / d_t * (p / phi_max)


def ate(
    distance: np.ndarray, phi: np.ndarray, d_t: float = DESIRED_DISTANCE, phi_max: float = PHI_MAX
) -> float:
    """Averaged tracking error (equation 2), dimensionless. NaN for an empty run."""
    e = step_errors(distance, phi, d_t, phi_max)
    return float(e.mean()) if e.size else math.nan


def ate_curve(
    distance: np.ndarray, phi: np.ndarray, d_t: float = DESIRED_DISTANCE, phi_max: float = PHI_MAX
) -> np.ndarray:
    """Running ATE (Figure 9): entry n is the ATE over steps 0..n. Shape (N,)."""
    e = step_errors(distance, phi, d_t, phi_max)
    return np.cumsum(e) / np.arange(1, e.size + 1)


@dataclass(frozen=True)
class DistanceStats:
    """Table 2's statistics of d(n) (m). std is the population standard deviation (ddof = 0)."""

    mean: float
    std: float
    min: float
    max: float

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def distance_stats(distance: np.ndarray) -> DistanceStats:
    """Mean, std, min, max (m) of d(n), shape (N,). Raises ValueError on an empty run."""
    d = np.asarray(distance, float)
    if d.size == 0:
        raise ValueError("distance statistics need at least one step")
    return DistanceStats(float(d.mean()), float(d.std()), float(d.min()), float(d.max()))


def first_lost_step(visible: np.ndarray, lost_after_steps: int = 1) -> int | None:
    """Index of the step at which the target counts as lost, or None if it never is.

    The target is lost at the first step that completes a run of `lost_after_steps` consecutive steps
    without it in view (the env ends the episode there: ``lost_after_s / control_period_s`` steps).

    Args:
        visible: bool (N,), whether the target showed in the camera at each step.
    """
    if lost_after_steps < 1:
        raise ValueError(f"lost_after_steps must be >= 1, got {lost_after_steps}")
    run = 0
    for n, seen in enumerate(np.asarray(visible, bool)):
        run = 0 if seen else run + 1
        if run >= lost_after_steps:
            return n
    return None


def time_in_view(visible: np.ndarray) -> float:
    """Share of steps (in [0, 1]) with the target in view; NaN for an empty run."""
    v = np.asarray(visible, bool)
    return float(v.mean()) if v.size else math.nan


def tracking_summary(distance: np.ndarray, phi: np.ndarray) -> dict:
    """The run's tracking figures: ATE, and mean, std, min and max of d(n) (m). Shapes (N,), (N,).

    One function for every reader of a run (the deploy loop's summary and ``snaketrack inspect``), so
    that they cannot disagree. Non-finite entries (ticks without a simulated world) are dropped.
    """
    d, p = np.asarray(distance, float), np.asarray(phi, float)
    ok = np.isfinite(d) & np.isfinite(p)
    d, p = d[ok], p[ok]
    if not d.size:
        return {"ate": math.nan, "distance_mean": math.nan, "distance_std": math.nan,
                "distance_min": math.nan, "distance_max": math.nan}  # fmt: skip
    return {"ate": ate(d, p), "distance_mean": float(d.mean()), "distance_std": float(d.std()),
            "distance_min": float(d.min()), "distance_max": float(d.max())}  # fmt: skip
