"""Head speed v_1 (m/s, along the head's heading): observation entry 16.

On the real robot there is no velocimeter. :class:`KinematicHeadSpeed` estimates v_1 from the joint
angles and velocities alone, from the constraint the passive wheels impose: a wheeled module rolls along
its own axis and does not slide sideways. In the head frame, module i's centre velocity is a linear function
of the unknowns (v_1, head yaw rate w) plus the known joint-rate terms; "no sideways velocity" for modules
1..8 gives 8 linear equations in 2 unknowns, solved by least squares each tick (closed form, about 6 us).
It needs no extra sensor, has no drift, and is exact for non-slipping wheels; it degrades when wheels
slip (pushing hard, or a stalled, straight body: then the system is ill-conditioned and the estimate is
low-passed towards 0). An IMU, where fitted, can replace it behind the same ``update()``; integrating
accelerometers alone drifts within seconds and is not offered.

:class:`snaketrack.sim.backend.SimHeadSpeed` reads the simulated robot's velocimeter behind the same
``update()``. The training env observes :class:`KinematicHeadSpeed` too (``EnvConfig.head_speed``), so a
policy trained there sees the estimate the robot will give it, with its lag and its dropouts.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from snaketrack.hardware.robot_description import SnakeSpec


class HeadSpeedSource(Protocol):
    name: str

    def reset(self) -> None: ...

    def update(self, joint_pos: np.ndarray, joint_vel: np.ndarray) -> float:
        """Head speed (m/s) given joint angles (rad) and velocities (rad/s), shapes (num_joints,)."""


def kinematic_head_speed(
    joint_pos: np.ndarray, joint_vel: np.ndarray, spacing_m: float
) -> tuple[float, float, float]:
    """(v_1 m/s, head yaw rate rad/s, condition number) from the no-side-slip constraints.

    Joint j sits halfway between modules j-1 and j; module i's heading is the sum of joints 1..i
    (counter-clockwise positive, the model's yaw axis +z); the body trails behind the head along -x.

    In the head frame, with n_i module i's lateral unit axis, m_i its centre and J_j joint j's position,
    module i's lateral velocity is ``n_i . (v_1 x_hat + w perp(m_i) + sum_{j<=i} dq_j perp(m_i - J_j))``,
    where perp rotates by +90 deg. Setting it to 0 for i = 1..n gives ``A [v_1, w] = b`` with A (n, 2);
    the 2 x 2 normal equations are accumulated module by module and solved in closed form, and the condition number
    of A is the square root of the ratio of the eigenvalues of A^T A.
    """
    half = 0.5 * spacing_m
    theta = 0.0
    mod_x = mod_y = 0.0  # centre of the previous module (the head's at the origin)
    back_x, back_y = -half, 0.0  # half a link backwards from it along its heading
    rate = moment_x = moment_y = 0.0  # sum_{j<=i} dq_j and sum_{j<=i} dq_j perp(J_j)
    g00 = g01 = g11 = r0 = r1 = 0.0  # A^T A and A^T b, accumulated module by module
    # plain floats: n = 8 terms are ~5x faster in a Python loop than as numpy array operations
    q = np.asarray(joint_pos, dtype=float).tolist()
    dq = np.asarray(joint_vel, dtype=float).tolist()
    if len(q) != len(dq):
        raise ValueError(f"joint_pos has {len(q)} values and joint_vel {len(dq)}: give one of each per joint")
    for q_j, dq_j in zip(q, dq, strict=True):
        joint_x, joint_y = mod_x + back_x, mod_y + back_y
        theta += q_j
        c, s = math.cos(theta), math.sin(theta)
        back_x, back_y = -half * c, -half * s
        mod_x, mod_y = joint_x + back_x, joint_y + back_y
        n_x, n_y = -s, c  # the module's lateral axis
        a1 = -mod_y * n_x + mod_x * n_y  # perp(m_i) . n_i
        rate += dq_j
        moment_x -= dq_j * joint_y
        moment_y += dq_j * joint_x
        b = -(a1 * rate - (moment_x * n_x + moment_y * n_y))
        g00 += n_x * n_x
        g01 += n_x * a1
        g11 += a1 * a1
        r0 += n_x * b
        r1 += a1 * b
    det = g00 * g11 - g01 * g01
    trace_half = 0.5 * (g00 + g11)
    spread = math.sqrt(max(trace_half * trace_half - det, 0.0))
    lam_min = trace_half - spread
    if det <= 0.0 or lam_min <= 0.0:
        return float("nan"), float("nan"), float("inf")
    v = (g11 * r0 - g01 * r1) / det
    w = (g00 * r1 - g01 * r0) / det
    return v, w, math.sqrt((trace_half + spread) / lam_min)


class KinematicHeadSpeed:
    """Head speed from joint motion (module docstring). ``max_condition``: above it (a nearly straight
    body, where forward speed is unobservable from joint motion) the estimate decays with ``decay`` per
    tick instead of being trusted. ``smoothing``: exponential smoothing factor in [0, 1) per tick."""

    name = "kinematic"

    def __init__(
        self,
        spec: SnakeSpec | None = None,
        max_condition: float = 200.0,
        decay: float = 0.9,
        smoothing: float = 0.3,
    ):
        self.spacing = (spec or SnakeSpec()).module_spacing
        self.max_condition = max_condition
        self.decay = decay
        self.smoothing = smoothing
        self.reset()

    def reset(self) -> None:
        self._v = 0.0

    def update(self, joint_pos: np.ndarray, joint_vel: np.ndarray) -> float:
        v, _, cond = kinematic_head_speed(joint_pos, joint_vel, self.spacing)
        if not np.isfinite(v) or cond > self.max_condition:
            self._v *= self.decay
        else:
            self._v = self.smoothing * self._v + (1 - self.smoothing) * v
        return self._v
