"""Target search: what the loop does when the camera row has shown no target for a while.

The policy was trained with the target in view and has no defined behaviour on an empty row (the paper
names this its limitation). :class:`TargetSearch` watches the row every tick: after ``after_s`` seconds
without a target it takes over from the controller with a slow turn toward the side the target was last
seen, built from the gait equation (:func:`snaketrack.controller.serpentine_wave` at a low temporal
frequency, plus a steering bias C of ``bias_rad`` toward that side); as soon as the row shows the target
again the controller is back in charge (reset first, so it starts from a clean state); after
``timeout_s`` seconds of searching the loop stops safely (:class:`SearchTimedOut`).

Modes (the recording's ``/loop/mode``): 0 :data:`MODE_POLICY`, 1 :data:`MODE_SEARCH`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snaketrack.controller import GaitParams, serpentine_wave
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.task import TASK

MODE_POLICY, MODE_SEARCH = 0, 1
MODE_NAMES = {MODE_POLICY: "policy", MODE_SEARCH: "search"}


class SearchTimedOut(RuntimeError):
    """The target stayed out of view for the whole search time."""


@dataclass(frozen=True)
class SearchConfig:
    """When and how the loop searches for a lost target."""

    after_s: float = TASK.lost_after_s
    """Seconds without a target in the row before the search starts (the task's "lost" time, 1 s)."""
    timeout_s: float = 30.0
    """Seconds of searching before the loop stops; inf searches until stopped."""
    bias_rad: float = 0.4
    """Steering bias C of the turn (rad), toward the side the target was last seen. 0.6 (near the
    baseline's steer_limit) curled the simulated snake until a joint held its 20 N m torque limit for 0.5 s
    (a TorqueSaturated stop); 0.4 turns it around in 5-6 s."""
    omega_rad_s: float = 2.0
    """Temporal frequency of the search wave (rad/s); the baseline's nominal is 3.0, so the turn is slow."""
    min_intensity: float = 1e-6
    """A row with any entry above this counts as "target in view" (row entries are in [0, 1])."""
    enabled: bool = True
    """False: never search (the controller acts on an empty row, as before)."""

    def __post_init__(self):
        if not self.after_s > 0 or not self.timeout_s > 0 or math.isnan(self.timeout_s):
            raise ValueError(f"after_s and timeout_s must be > 0, got {self.after_s}, {self.timeout_s}")


def row_moment(row: np.ndarray) -> float | None:
    """Where the target is in the row: -1 (left edge) .. +1 (right edge), None when the row is empty."""
    r = np.asarray(row, dtype=float)
    total = float(r.sum())
    if not total > 0:
        return None
    w = r.size
    centroid = float((np.arange(w) * r).sum() / total)
    return (centroid + 0.5 - w / 2) / (w / 2)


class TargetSearch:
    """Decides each tick whether the controller or the search drives the joints (module docstring).

    Call :meth:`update` with the tick's row and time, then :meth:`act` when it returns MODE_SEARCH."""

    def __init__(self, config: SearchConfig = SearchConfig(), params: GaitParams = GaitParams(),
                 num_joints: int = PAPER_INTERFACE.num_joints):  # fmt: skip
        self.config = config
        self.params = params
        self.num_joints = num_joints
        self.reset()

    def reset(self) -> None:
        self.mode = MODE_POLICY
        self._last_seen_t: float | None = None
        self._side = 1.0  # +1 right, -1 left; right until the target has been seen
        self._search_t0 = 0.0
        self._phase = 0.0
        self._last_t: float | None = None
        self.searches = 0
        """Searches started."""
        self.recoveries = 0
        """Searches that found the target again."""
        self.last_search_s = 0.0
        """Length (s) of the last finished search."""

    @property
    def side(self) -> str:
        return "right" if self._side > 0 else "left"

    def update(self, row: np.ndarray, t: float) -> tuple[int, str | None]:
        """(mode, event) for the tick at loop time `t` (s) whose camera row is `row` (32 values in [0, 1]).

        event: a sentence for the recording when the mode changed, else None. Raises :class:`SearchTimedOut`
        when the search has run for ``timeout_s``."""
        cfg = self.config
        seen = np.asarray(row).max(initial=0.0) > cfg.min_intensity
        if self._last_seen_t is None:
            self._last_seen_t = t  # the run's start counts as "seen": searching starts after_s into a run
        if seen:
            m = row_moment(row)
            if m is not None and abs(m) > 0.05:
                self._side = 1.0 if m > 0 else -1.0
            self._last_seen_t = t
            if self.mode == MODE_SEARCH:
                self.mode = MODE_POLICY
                self.recoveries += 1
                self.last_search_s = t - self._search_t0
                return (
                    self.mode,
                    f"target found again after {self.last_search_s:.1f} s of search; policy resumes",
                )
            return self.mode, None
        if not cfg.enabled:
            return self.mode, None
        if self.mode == MODE_POLICY and t - self._last_seen_t >= cfg.after_s:
            self.mode = MODE_SEARCH
            self.searches += 1
            self._search_t0 = t
            self._last_t = None
            return self.mode, (f"target out of view for {t - self._last_seen_t:.1f} s: searching, turning "
                               f"{self.side} (the side it was last seen)")  # fmt: skip
        if self.mode == MODE_SEARCH and t - self._search_t0 >= cfg.timeout_s:
            self.last_search_s = t - self._search_t0
            raise SearchTimedOut(f"target not found after searching for {self.last_search_s:.1f} s "
                                 f"(--search-timeout-s {cfg.timeout_s:g})")  # fmt: skip
        return self.mode, None

    def act(self, t: float) -> np.ndarray:
        """The search gait's joint targets (rad), shape (num_joints,), at loop time `t` (s)."""
        dt = PAPER_INTERFACE.control_period_s if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        self._phase += self.config.omega_rad_s * dt
        wave = serpentine_wave(self.params, self._phase, self.num_joints) + self._side * self.config.bias_rad
        lim = PAPER_INTERFACE.joint_limit_rad
        return np.clip(wave, -lim, lim)
