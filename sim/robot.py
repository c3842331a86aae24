"""The simulated snake: named access to a MuJoCo model of the tracking world.

Used by the training env and, behind the simulated CAN servos, by the deploy loop's ``--bus sim``.
Everything is looked up by name once; units are SI (m, rad, s).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from snaketrack.hardware.robot_description import SnakeSpec, joint_names, module_names
from snaketrack.interface import PAPER_INTERFACE, PolicyInterface
from snaketrack.sim.scene import SceneSpec, build_model
from snaketrack.task import TASK


def wrap_angle(a):
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def _wrap_angle_float(a: float) -> float:
    """:func:`wrap_angle` of one angle (rad) as a Python float: the same operations (Python's float modulo
    is numpy's), so the same result to the bit, at a tenth of the cost."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class SimRobot:
    """The snake and the target ball in one MuJoCo model."""

    def __init__(
        self,
        snake: SnakeSpec = SnakeSpec(),
        scene: SceneSpec = SceneSpec(),
        interface: PolicyInterface = PAPER_INTERFACE,
        model: mujoco.MjModel | None = None,
    ):
        self.snake, self.scene, self.interface = snake, scene, interface
        self.model = model if model is not None else build_model(snake, scene, interface)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.substeps = interface.physics_substeps
        joints = joint_names(snake)
        self._qpos_adr = np.array([m.joint(j).qposadr[0] for j in joints])
        self._dof_adr = np.array([m.joint(j).dofadr[0] for j in joints])
        self._act_ids = np.array([m.actuator(j).id for j in joints])
        self._module_ids = np.array([m.body(b).id for b in module_names(snake)])
        self._head_body = m.body("m0").id
        self._head_vel_adr = int(m.sensor("head_vel").adr[0])
        self._target_mocap = m.body("target").mocapid[0]
        self._target_z = scene.target_radius
        # Views of the rows read every control step (MjData's arrays stay where they are for its lifetime):
        self._head_pos = self.data.xpos[self._head_body]
        """The head module's centre (m), shape (3,)."""
        self._head_xy = self._head_pos[:2]
        """Its first two entries, (x, y), shape (2,)."""
        self._head_rot = self.data.xmat[self._head_body]
        """The head module's rotation matrix, row-major, shape (9,)."""
        self._target_pos = self.data.mocap_pos[self._target_mocap]
        """The target ball's centre (m), shape (3,)."""
        self._target_xy = self._target_pos[:2]
        """Its first two entries, (x, y), shape (2,)."""
        mujoco.mj_forward(m, self.data)

    @property
    def actuator_ids(self) -> np.ndarray:
        """MuJoCo actuator ids of the joint servos, shape (num_joints,), head to tail."""
        return self._act_ids.copy()

    @property
    def joint_dof_adr(self) -> np.ndarray:
        """Indices of the yaw joints in ``data.qvel`` / ``qfrc_applied``, shape (num_joints,)."""
        return self._dof_adr.copy()

    def reset(self, joint_pos: np.ndarray | None = None, target_xy=(TASK.desired_distance_m, 0.0)) -> None:
        """Put the snake straight (or at `joint_pos`, rad) at the origin heading +x, at rest."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if joint_pos is not None:
            d.qpos[self._qpos_adr] = joint_pos
            d.ctrl[self._act_ids] = joint_pos
        self.set_target(target_xy)
        mujoco.mj_forward(m, d)

    def set_joint_targets(self, targets_rad: np.ndarray) -> None:
        """Position-servo targets (rad), shape (num_joints,), head to tail; clipped to the joint range."""
        lim = self.snake.joint_limit
        self.data.ctrl[self._act_ids] = np.asarray(targets_rad).clip(-lim, lim)

    def step(self, seconds: float | None = None) -> None:
        """Advance the physics by one control period (or by `seconds`, a multiple of the timestep)."""
        n = self.substeps if seconds is None else round(seconds / self.model.opt.timestep)
        mujoco.mj_step(self.model, self.data, nstep=n)

    def set_target(self, xy) -> None:
        """Place the target ball's centre above (x, y) in m."""
        self._target_pos[:] = (xy[0], xy[1], self._target_z)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def joint_pos(self) -> np.ndarray:
        """Joint angles (rad), shape (num_joints,): a copy (indexing with an index array copies)."""
        return self.data.qpos[self._qpos_adr]

    def joint_vel(self) -> np.ndarray:
        """Joint angular velocities (rad/s), shape (num_joints,): a copy (index-array indexing copies)."""
        return self.data.qvel[self._dof_adr]

    def head_speed(self) -> float:
        """Head module velocity along its own heading (m/s)."""
        return float(self.data.sensordata[self._head_vel_adr])

    def head_xy(self) -> np.ndarray:
        """Head module centre (m), shape (2,)."""
        return self._head_xy.copy()

    def head_heading(self) -> float:
        """Heading of the head module (rad, 0 along +x, counter-clockwise positive)."""
        r = self._head_rot.tolist()
        return math.atan2(r[3], r[0])

    def module_xy(self) -> np.ndarray:
        """Module centres (m), shape (num_modules, 2), head first."""
        return self.data.xpos[self._module_ids, :2].copy()

    def target_xy(self) -> np.ndarray:
        """The target ball's centre (m), shape (2,)."""
        return self._target_xy.copy()

    def distance_and_bearing(self) -> tuple[float, float]:
        """Head-to-target distance (m) and signed bearing error (rad; + means the target is to the left)."""
        target_x, target_y, _ = self._target_pos.tolist()
        head_x, head_y, _ = self._head_pos.tolist()
        dx, dy = target_x - head_x, target_y - head_y
        bearing = _wrap_angle_float(math.atan2(dy, dx) - self.head_heading())
        return math.hypot(dx, dy), bearing
