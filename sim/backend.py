"""``--bus sim``: the MuJoCo snake behind the simulated CAN servos, the target on a track, the head camera.

- :class:`SimBackend` owns the robot, the servos (on the virtual bus the loop's ServoBus talks to, moved by
  :class:`~snaketrack.sim.servo_dynamics.MuJoCoServoDynamics`) and the target's pacer. It runs on the
  loop's clock: with ``realtime=False`` that is a stepped clock the loop and the servos share, the servos
  answer each frame inside the loop's send and the physics advances exactly to each tick's time in
  :meth:`SimBackend.before_tick`, so a run goes as fast as the CPU allows and is deterministic.
- :class:`SimCamera`: the head camera of the simulated robot, rendered at a real camera's resolution
  (default 640 x 400, 16:10 like the policy's 32 x 20 grid) so that the deploy path runs the same area
  resize and colour extraction as on the robot.
- :class:`SimHeadSpeed`: the simulated robot's velocimeter, the head speed the training env observes.

Tick order (the training env's order): at tick k the physics has reached t_k; the target makes its k-th
move along the track; the camera renders; the loop computes and sends the command, which drives the
physics over [t_k, t_k+1]. Joint feedback comes from the previous exchange (one period old), as on the
robot.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from snaketrack.camera import CameraError, check_frame
from snaketrack.hardware.servo_config import ServoConfig
from snaketrack.hardware.sim_servos import SimServos
from snaketrack.sim.cameras import RenderedCamera
from snaketrack.sim.robot import SimRobot
from snaketrack.sim.servo_dynamics import MuJoCoServoDynamics
from snaketrack.sim.tracks import PaceRule, TargetPacer, make_track, start_point
from snaketrack.task import TASK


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
        realtime: False: lockstep, `clock` a stepped clock the loop advances (faster than real time).
        clock: the loop's clock (``now()``, ``sleep_until()``); the servos and the physics follow it.
        target_start_distance: the target starts this far (m) ahead of the head, as in the env ...
        target_start_bearing: ... and this far (rad, + left) off the robot's straight heading.
    """

    def __init__(
        self,
        config: ServoConfig,
        track: str = "random",
        track_seed: int = 1,
        pace: str = "authors",
        realtime: bool = False,
        *,
        clock,
        target_start_distance: float = TASK.desired_distance_m,
        target_start_bearing: float = 0.0,
    ):
        if config.bus.interface != "virtual":
            raise ValueError(f"the simulated robot answers on a virtual bus, not {config.bus.interface!r}")
        self.lock = threading.RLock()
        self.robot = SimRobot()
        self.robot.reset()
        self.track = make_track(track, track_seed)
        self.track_name, self.track_seed, self.pace = track, track_seed, pace
        origin = start_point(self.robot.head_xy(), target_start_distance, target_start_bearing)
        self.pacer = TargetPacer(self.track, origin, PaceRule(mode=pace))
        self.robot.set_target(self.pacer.pose()[0])
        self.realtime = realtime
        self.clock = clock
        self.dynamics = MuJoCoServoDynamics(self.robot, config, self.lock)
        self._lead = 0.0
        # The servos step the physics up to their clock; in lockstep it is the loop's clock plus half a
        # physics step, so that float rounding never leaves a step undone.
        servo_clock = self.clock.now if realtime else (lambda: self.clock.now() + self._lead)
        # Firmware watchdog: three control periods (the real servos' setting must exceed one period too).
        # Realtime: a thread answers the bus, as the robot's servos would. Lockstep: nothing happens between
        # the loop's calls, so the servos answer each frame inside the loop's send and the physics steps in
        # before_tick (no thread hand-offs, no polling).
        self.servos = SimServos(config, dynamics=self.dynamics, poll_s=0.001, clock=servo_clock, max_catch_up_s=0.25,
                                watchdog_timeout_s=3 * TASK.control_period_s, threaded=realtime)  # fmt: skip
        self._lead = self.dynamics.dt_s / 2
        self._moves = 0
        self._held_target: np.ndarray | None = None

    def step_physics(self, t: float) -> None:
        """Lockstep only: step the physics (and the servos' watchdog and delayed replies) up to the loop's
        time `t` (s). Raises ServoError if the simulated servos stopped, RuntimeError if the physics did not
        reach `t`."""
        if self.realtime:
            return
        self.servos.poll()
        self.servos.check()
        if self.robot.time < t - self.dynamics.dt_s / 2:
            raise RuntimeError(f"the physics is at t={self.robot.time:.4f} s, behind the loop's t={t:.4f} s")

    def before_tick(self, t: float, move_target: bool) -> None:
        """Called by the loop at each tick's time `t` (loop clock, s) before the camera is read."""
        self.step_physics(t)
        if move_target and self._held_target is None:
            with self.lock:
                self.pacer.advance(TASK.control_period_s, self.robot.head_xy())
                self.robot.set_target(self.pacer.pose()[0])
                self._moves += 1

    def place_target(self, xy) -> None:
        """Teleport the target to world position `xy` (m, shape (2,)) and keep it there: the track no longer
        moves it (tests of the loop's target search)."""
        xy = np.array(xy, dtype=float).reshape(2)
        with self.lock:
            self._held_target = xy
            self.robot.set_target(xy)

    def place_target_relative(self, distance_m: float, bearing_rad: float) -> np.ndarray:
        """:meth:`place_target` at `distance_m` from the head and `bearing_rad` off its heading (+ left,
        counter-clockwise; pi: behind). Returns the world position (m)."""
        with self.lock:
            a = self.robot.head_heading() + bearing_rad
            xy = self.robot.head_xy() + distance_m * np.array([np.cos(a), np.sin(a)])
        self.place_target(xy)
        return xy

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


class SimCamera:
    """The simulated robot's head camera, rendered offscreen by MuJoCo.

    Args:
        backend: :class:`SimBackend` (its model, data and lock).
        width, height: frame size (px); keep 16:10 so square pixels map onto the 32 x 20 grid.
    """

    def __init__(self, backend, width: int = 640, height: int = 400):
        self.backend = backend
        self.name = f"sim {width}x{height}"
        with backend.lock:
            self._camera = RenderedCamera(backend.robot.model, width, height)
        self._closed = False

    def read(self) -> np.ndarray:
        if self._closed:
            raise CameraError(f"{self.name}: read after close()")
        with self.backend.lock:
            frame = self._camera.frame(self.backend.robot.data)
        return check_frame(frame, self.name)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._camera.close()


class SimHeadSpeed:
    """The simulated robot's head velocimeter (m/s), the value the training env observes."""

    name = "sim_velocimeter"

    def __init__(self, backend: SimBackend):
        self.backend = backend

    def reset(self) -> None:
        pass

    def update(self, joint_pos: np.ndarray, joint_vel: np.ndarray) -> float:
        with self.backend.lock:
            return self.backend.robot.head_speed()
