"""Perception randomization: what a real camera and classifier do to the target row, as named terms.

The simulator's row is exact coverage; a real one is not. Each term below models one way the robot's row
differs, is drawn once per episode (:func:`sample_perception`) and applied every step by
:class:`RowCorruptor`, in this order:

``frame_latency_steps``
    The camera and its pipeline deliver the row this many control periods late (0 or 1).
``missed_share``
    A partly occluded or over-exposed ball: each step the covered cells lose a share U(0, missed_share)
    of their coverage (the classifier misses those pixels).
``blur``
    Defocus and motion blur spread coverage to the neighbouring cells: the row is convolved with
    [blur / 2, 1 - blur, blur / 2] (the total is kept).
``coverage_noise_std``
    Per-cell noise on covered cells: N(0, coverage_noise_std), the flicker of edge pixels.
``spurious_blob_rate``
    Other red things the classifier takes for the target: each step, with this probability, one or two
    neighbouring cells read a coverage U(0.05, 0.3).

All arrays are rows of shape (num_cells,) with coverage in [0, 1]; the result is clipped to [0, 1].
What each term does to the tracking figures is measured in ``reports/policy/perception_terms.md``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class PerceptionRandomization:
    """Ranges of the per-episode perception draws; (lo, hi) pairs are uniform."""

    frame_latency_steps: tuple[int, int] = (0, 1)
    """Row delay in whole control periods, inclusive range."""
    missed_share: tuple[float, float] = (0.0, 0.3)
    """Upper bound of the share of the target's coverage lost per step."""
    blur: tuple[float, float] = (0.0, 0.4)
    """Weight moved to the two neighbouring cells."""
    coverage_noise_std: tuple[float, float] = (0.0, 0.03)
    """Std of the noise on covered cells (coverage units)."""
    spurious_blob_rate: tuple[float, float] = (0.0, 0.03)
    """Per-step probability of a false-positive blob."""


NO_PERCEPTION_NOISE = PerceptionRandomization(
    frame_latency_steps=(0, 0),
    missed_share=(0.0, 0.0),
    blur=(0.0, 0.0),
    coverage_noise_std=(0.0, 0.0),
    spurious_blob_rate=(0.0, 0.0),
)
"""Every perception range at 0: the clean ray-cast row (``snaketrack train --no-perception-noise``)."""


@dataclass(frozen=True)
class PerceptionDraw:
    """One episode's perception values; the defaults change nothing (no randomization)."""

    frame_latency_steps: int = 0
    missed_share: float = 0.0
    blur: float = 0.0
    coverage_noise_std: float = 0.0
    spurious_blob_rate: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def sample_perception(cfg: PerceptionRandomization, rng: np.random.Generator) -> PerceptionDraw:
    """Draw one episode's perception values."""
    lo, hi = cfg.frame_latency_steps
    return PerceptionDraw(
        frame_latency_steps=int(rng.integers(lo, hi, endpoint=True)),
        missed_share=float(rng.uniform(*cfg.missed_share)),
        blur=float(rng.uniform(*cfg.blur)),
        coverage_noise_std=float(rng.uniform(*cfg.coverage_noise_std)),
        spurious_blob_rate=float(rng.uniform(*cfg.spurious_blob_rate)),
    )


class RowCorruptor:
    """Applies one episode's :class:`PerceptionDraw` to each step's exact row (see the module docstring)."""

    def __init__(self, draw: PerceptionDraw, rng: np.random.Generator):
        self.draw = draw
        self.rng = rng
        self._delayed: deque[np.ndarray] = deque(maxlen=draw.frame_latency_steps + 1)
        self.active = draw != PerceptionDraw()
        """False when the draw changes nothing (no randomization): rows pass through untouched."""

    def __call__(self, row: np.ndarray) -> np.ndarray:
        """The row the robot would see, given the exact coverage `row` (num_cells,) of this step."""
        d, rng = self.draw, self.rng
        if not self.active:
            return row
        self._delayed.append(np.asarray(row, dtype=np.float64))
        out = self._delayed[0].copy()
        covered = out > 0
        if d.missed_share > 0:
            out[covered] *= 1.0 - rng.uniform(0.0, d.missed_share)
        if d.blur > 0:
            neighbours = np.zeros_like(out)  # left + right neighbour, 0 beyond the ends
            neighbours[1:] = out[:-1]
            neighbours[:-1] += out[1:]
            out = (1 - d.blur) * out + d.blur / 2 * neighbours
            covered = out > 0
        if d.coverage_noise_std > 0:
            out[covered] += rng.normal(0.0, d.coverage_noise_std, int(covered.sum()))
        if d.spurious_blob_rate > 0 and rng.random() < d.spurious_blob_rate:
            start = int(rng.integers(out.size))
            width = int(rng.integers(1, 3))
            out[start : start + width] = np.maximum(out[start : start + width], rng.uniform(0.05, 0.3))
        return np.clip(out, 0.0, 1.0).astype(np.float32)
