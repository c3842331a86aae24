"""The simulated servos' physics is the MuJoCo snake (``--bus sim``).

:class:`MuJoCoServoDynamics` is the :class:`~snaketrack.hardware.sim_servos.ServoDynamics` hook: the MIT
command each simulated servo executes becomes the gains and target of the joint's MuJoCo position actuator
(``tau = kp (p - q) - kd dq``, clipped to the servo's torque limit; velocity target and feed-forward torque
are applied as a generalised force), one ``mj_step`` per hook step, and the joints' state goes back to
:class:`~snaketrack.hardware.sim_servos.SimServos`, which encodes it into reply frames.
"""

from __future__ import annotations

import threading

import mujoco
import numpy as np

from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.sim_servos import ServoCommands, ServoStates


class MuJoCoServoDynamics:
    """The servos' physics is the MuJoCo snake. Arrays: shape (num_joints,), servo space (see the joint map's
    sign and offset). ``lock`` guards ``robot.data`` against the camera rendering from another thread."""

    def __init__(self, robot, config: ServoConfig, lock: threading.RLock):
        self.robot = robot
        self.config = config
        self.lock = lock
        m = robot.model
        self.dt_s = float(m.opt.timestep)
        self._act = robot.actuator_ids
        self._dof = robot.joint_dof_adr
        self._signs = config.signs
        self._offsets = config.offsets_rad
        t_max = np.array([j.model.t_max for j in config.joints])
        lim = np.minimum(np.abs(m.actuator_forcerange[self._act, 1]), t_max)
        m.actuator_forcerange[self._act, 0] = -lim
        m.actuator_forcerange[self._act, 1] = lim
        self._tau = np.zeros(len(self._act))
        self.steps = 0

    def state(self) -> ServoStates:
        with self.lock:
            q, dq = self.robot.joint_pos(), self.robot.joint_vel()
        return ServoStates(self._signs * q + self._offsets, self._signs * dq, self._signs * self._tau)

    def step(self, commands: ServoCommands) -> ServoStates:
        s = self._signs
        target = s * (commands.position_rad - self._offsets)
        m, d = self.robot.model, self.robot.data
        with self.lock:
            m.actuator_gainprm[self._act, 0] = commands.kp
            m.actuator_biasprm[self._act, 1] = -commands.kp
            m.actuator_biasprm[self._act, 2] = -commands.kd
            d.ctrl[self._act] = target
            d.qfrc_applied[self._dof] = s * (commands.kd * commands.velocity_rad_s + commands.torque_nm)
            mujoco.mj_step(m, d)
            self._tau = d.actuator_force[self._act] + d.qfrc_applied[self._dof]
            self.steps += 1
        return self.state()
