"""Head speed v_1 (m/s, along the head's heading): observation entry 16.

On the real robot there is no velocimeter. :class:`KinematicHeadSpeed` estimates v_1 from the joint
angles and velocities alone, from the constraint the passive wheels impose: a wheeled module rolls along
its own axis and does not slide sideways. In the head frame, module i's centre velocity is a linear function
of the unknowns (v_1, head yaw rate w) plus the known joint-rate terms; "no sideways velocity" for modules
1..8 gives 8 linear equations in 2 unknowns, solved by least squares each tick (a few microseconds).
It needs no extra sensor, has no drift, and is exact for non-slipping wheels; it degrades when wheels
slip (pushing hard, or a stalled, straight body: then the system is ill-conditioned and the estimate is
low-passed towards 0). An IMU, where fitted, can replace it behind the same ``update()``; integrating
accelerometers alone drifts within seconds and is not offered.

:class:`snaketrack.sim.backend.SimHeadSpeed` reads the simulated robot's velocimeter (what the training
env observes) behind the same ``update()``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from snaketrack.hardware.robot_description import SnakeSpec


class HeadSpeedSource(Protocol):
    name: str

    def reset(self) -> None: ...

    def update(self, joint_pos: np.ndarray, joint_vel: np.ndarray) -> float:
        """Head speed (m/s) given joint angles (rad) and velocities (rad/s), shapes (num_joints,)."""


def _perp(v: np.ndarray) -> np.ndarray:
    """Rotate planar vectors (..., 2) by +90 deg: the velocity of a point at v under unit yaw rate."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def kinematic_head_speed(
    joint_pos: np.ndarray, joint_vel: np.ndarray, spacing_m: float
) -> tuple[float, float, float]:
    """(v_1 m/s, head yaw rate rad/s, condition number) from the no-side-slip constraints.

    Joint j sits halfway between modules j-1 and j; module i's heading is the sum of joints 1..i
    (counter-clockwise positive, the model's yaw axis +z); the body trails behind the head along -x.
    """
    q = np.asarray(joint_pos, dtype=float)
    dq = np.asarray(joint_vel, dtype=float)
    n = q.size
    theta = np.concatenate([[0.0], np.cumsum(q)])  # module headings, head frame, (n+1,)
    back = -0.5 * spacing_m * np.stack([np.cos(theta), np.sin(theta)], axis=1)  # half a link backwards
    joints = np.zeros((n, 2))
    modules = np.zeros((n + 1, 2))
    for i in range(1, n + 1):
        joints[i - 1] = modules[i - 1] + back[i - 1]
        modules[i] = joints[i - 1] + back[i]
    normals = np.stack([-np.sin(theta[1:]), np.cos(theta[1:])], axis=1)  # (n, 2) lateral axes of modules 1..n
    a = np.stack([normals[:, 0], np.einsum("ij,ij->i", normals, _perp(modules[1:]))], axis=1)  # (n, 2)
    # joint j's rate moves modules j..n about joint j
    rel = modules[1:, None, :] - joints[None, :, :]  # (module, joint, 2)
    mask = np.tril(np.ones((n, n)))  # module i (row) moves with joints 1..i
    b = -np.einsum("ij,ijk,ik->i", mask * dq[None, :], _perp(rel), normals)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    return float(sol[0]), float(sol[1]), float(np.linalg.cond(a))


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
