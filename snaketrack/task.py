"""The tracking task, written once: what "following the ball" means in numbers.

Every default in the package that is a fact of the task (how far to stay, how fast the target goes, when
it counts as lost, how far the joints may turn, how often the policy acts) reads :data:`TASK`. The
figures are the paper's; ``docs/reference.md`` says where each comes from.

Joint limits and the control period are part of the policy's interface (they are hashed into every
policy file), so :class:`TaskSpec` reads them from :data:`snaketrack.interface.PAPER_INTERFACE` instead
of holding a second copy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from snaketrack.interface import PAPER_INTERFACE, PolicyInterface


@dataclass(frozen=True)
class TaskSpec:
    """The target-tracking task of Bing et al. 2020 (section 3.3). Lengths in m, times in s."""

    desired_distance_m: float = 4.0
    """d_t: the distance from the head to the target the robot should keep."""
    pace_band_m: tuple[float, float] = (2.0, 6.0)
    """The "authors" pace keeps the target inside this band: it is pushed ahead when the robot comes
    nearer than the low end and waits while the robot is farther than the high end."""
    target_speed_m_s: float = 0.3
    """v_t: the target's speed along its track."""
    lost_after_s: float = 1.0
    """Out of view for this long, the target counts as lost (the env ends the episode there)."""
    settle_steps: int = 300
    """Control steps left out of a run's mean distance: the start from rest (15 s at 20 Hz)."""
    phi_max_rad: float = math.radians(60.0)
    """phi_max of the ATE (equation 2): the bearing error that counts as a full miss."""
    interface: PolicyInterface = PAPER_INTERFACE

    @property
    def joint_limit_rad(self) -> float:
        """Joint targets and joint travel span [-joint_limit_rad, +joint_limit_rad] (rad)."""
        return self.interface.joint_limit_rad

    @property
    def control_period_s(self) -> float:
        """Seconds between policy actions."""
        return self.interface.control_period_s

    @property
    def lost_after_steps(self) -> int:
        """:attr:`lost_after_s` in control steps (at least one)."""
        return max(1, round(self.lost_after_s / self.control_period_s))


TASK = TaskSpec()
"""The task this version of the code trains for, evaluates and deploys."""
