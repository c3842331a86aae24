"""``--bus sim``: the MuJoCo snake behind the simulated CAN servos, the target on a track, the head camera.

- :class:`MuJoCoServoDynamics` is the :class:`~snaketrack.hardware.sim_servos.ServoDynamics` hook: the MIT
  command each simulated servo executes becomes the gains and target of the joint's MuJoCo position
  actuator (``tau = kp (p - q) - kd dq``, clipped to the servo's torque limit; velocity target and feed-forward
  torque are applied as a generalised force), one ``mj_step`` per hook step, and the joints' state goes back
  to :class:`~snaketrack.hardware.sim_servos.SimServos`, which encodes it into reply frames.
- :class:`SimBackend` owns the robot, the servos (on the virtual bus the loop's ServoBus talks to), the
  target's pacer and the clock. With ``realtime=False`` the loop and the servos share a
  :class:`SteppedClock`: the servo thread advances the physics exactly to each tick's time, so a run goes as
  fast as the CPU allows and is deterministic.

Tick order (the training env's order): at tick k the physics has reached t_k; the target makes its k-th
move along the track; the camera renders; the loop computes and sends the command, which drives the
physics over [t_k, t_k+1]. Joint feedback comes from the previous exchange (one period old), as on the
robot.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.sim_servos import ServoCommands, ServoStates, SimServos
from snaketrack.interface import POLICY_INTERFACE


class SteppedClock:
    """Simulated seconds that move only when the loop says so (``sleep_until``). Thread-safe reads."""

    def __init__(self, start_s: float = 0.0):
        self._t = float(start_s)

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        self._t = max(self._t, float(t))


class RealClock:
    """``time.monotonic`` seconds; ``sleep_until`` sleeps (never past a 1 s step, so a wrong deadline
    cannot hang the loop)."""

    @staticmethod
    def now() -> float:
        return time.monotonic()

    @staticmethod
    def sleep_until(t: float) -> None:
        remaining = t - time.monotonic()
        if remaining > 0:
            time.sleep(min(remaining, 1.0))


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
        import mujoco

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


@dataclass(frozen=True)
class SimTickState:
    """What the simulated world looks like at one tick (m, rad)."""

    head_xy: np.ndarray
    heading: float
    target_xy: np.ndarray
    module_xy: np.ndarray
    distance: float
    bearing: float


class SimBackend:
    """The simulated robot and world behind the virtual CAN bus.

    Args:
        config: the servo joint map; the servos answer on ``config.bus`` (must be the virtual interface).
        track, track_seed, pace: the target's track ("random", "line", ...) and pace ("authors" or "constant").
        realtime: False: lockstep on a :class:`SteppedClock` (faster than real time).
        target_start_distance: the target starts this far (m) ahead of the head, as in the env.
    """

    def __init__(
        self,
        config: ServoConfig,
        track: str = "random",
        track_seed: int = 1,
        pace: str = "authors",
        realtime: bool = False,
        target_start_distance: float = 4.0,
    ):
        import snaketrack.train  # noqa: F401 - sets MUJOCO_GL=egl before MuJoCo loads
        from snaketrack.train.sim_robot import SimRobot
        from snaketrack.train.tracks import PaceRule, TargetPacer, make_track

        if config.bus.interface != "virtual":
            raise ValueError(f"the simulated robot answers on a virtual bus, not {config.bus.interface!r}")
        self.lock = threading.RLock()
        self.robot = SimRobot()
        self.robot.reset()
        self.track = make_track(track, track_seed)
        self.track_name, self.track_seed, self.pace = track, track_seed, pace
        origin = self.robot.head_xy() + np.array([target_start_distance, 0.0])
        self.pacer = TargetPacer(self.track, origin, PaceRule(mode=pace))
        self.robot.set_target(self.pacer.pose()[0])
        self.realtime = realtime
        self.clock = RealClock() if realtime else SteppedClock()
        self.dynamics = MuJoCoServoDynamics(self.robot, config, self.lock)
        self._lead = 0.0
        # The servo thread steps the physics up to its clock; in lockstep it reads the loop's clock plus half
        # a physics step, so that float rounding never leaves a step undone.
        servo_clock = self.clock.now if realtime else (lambda: self.clock.now() + self._lead)
        # Firmware watchdog: three control periods (the real servos' setting must exceed one period too).
        self.servos = SimServos(config, dynamics=self.dynamics, poll_s=0.001, clock=servo_clock, max_catch_up_s=0.25,
                                watchdog_timeout_s=3 * POLICY_INTERFACE.control_period_s)  # fmt: skip
        self._lead = self.dynamics.dt_s / 2
        self._moves = 0

    def wait_physics(self, t: float, timeout_s: float = 2.0) -> None:
        """Block until the physics reached simulated time `t` (s) (lockstep only). Raises TimeoutError."""
        if self.realtime:
            return
        deadline = time.monotonic() + timeout_s
        while self.robot.time < t - self.dynamics.dt_s / 2:
            self.servos.check()
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"simulated servos did not advance the physics to t={t:.3f} s within {timeout_s} s"
                )
            time.sleep(0.0002)

    def before_tick(self, t: float, move_target: bool) -> None:
        """Called by the loop at each tick's time `t` (loop clock, s) before the camera is read."""
        self.wait_physics(t)
        if move_target:
            with self.lock:
                self.pacer.advance(POLICY_INTERFACE.control_period_s, self.robot.head_xy())
                self.robot.set_target(self.pacer.pose()[0])
                self._moves += 1

    def state(self) -> SimTickState:
        with self.lock:
            r = self.robot
            d, b = r.distance_and_bearing()
            return SimTickState(r.head_xy(), r.head_heading(), r.target_xy(), r.module_xy(), d, b)

    def describe(self) -> dict:
        return {
            "track": self.track_name,
            "track_seed": self.track_seed,
            "pace": self.pace,
            "realtime": self.realtime,
        }

    def close(self) -> None:
        self.servos.shutdown()
