"""Controllers: given what the robot senses, return joint targets.

Every controller in the project has this shape, in training evaluation and in the deploy loop alike:
:meth:`Controller.reset` at the start of a run, then :meth:`Controller.act` once per control period with a
:class:`Sensed` bundle, returning joint targets in radians (head to tail).

- :class:`GaitEquationController`: the paper's baseline (section 4), a serpentine gait equation whose
  steering bias C comes from a PI controller on the red pixels' horizontal moment and whose wave speed
  comes from the red pixel count (the distance proxy).
- The ONNX policy (``snaketrack.deploy.policy_runner.OnnxPolicyController``) builds the policy's
  observation from the same bundle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from snaketrack.calibration.colour_model import ColourModel, red_intensity
from snaketrack.interface import POLICY_INTERFACE, PolicyInterface


@dataclass(frozen=True)
class Sensed:
    """What the robot senses at one control tick.

    Attributes:
        time_s: seconds since the run started.
        joint_pos: joint angles (rad), shape (num_joints,), head to tail.
        joint_vel: joint angular velocities (rad/s), shape (num_joints,).
        head_speed: head module velocity along its heading (m/s).
        frame_bgr: the head camera's frame, uint8 BGR, shape (H, W, 3) (a (1, 32, 3) row is allowed).
    """

    time_s: float
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    head_speed: float
    frame_bgr: np.ndarray


class Controller(Protocol):
    """Anything that maps what the robot senses to joint targets."""

    name: str

    def reset(self) -> None:
        """Forget all internal state; called before each run."""

    def act(self, sensed: Sensed) -> np.ndarray:
        """Joint targets (rad), shape (num_joints,), head to tail."""


@dataclass(frozen=True)
class GaitParams:
    """Parameters of the gait equation alpha(m, t) = (m/M x + y) A sin(phi(t) - lambda m) + C.

    The phase phi advances at omega (rad/s), set by the speed controller; the wave travels head to tail,
    which drives the snake forward. Angles in rad.
    """

    amplitude: float = 0.45
    """A: serpentine amplitude (rad)."""
    spatial_freq: float = 0.6
    """lambda: phase lag between neighbouring joints (rad)."""
    omega_nominal: float = 2 * math.pi * 0.5
    """Temporal frequency (rad/s) when the target is at the desired distance."""
    omega_max: float = 2 * math.pi * 1.0
    """Upper bound on the temporal frequency (rad/s)."""
    shape_x: float = 0.0
    """x: amplitude growth along the body."""
    shape_y: float = 1.0
    """y: constant amplitude factor."""
    steer_kp: float = 0.25
    """Proportional gain from the target's horizontal moment (in [-1, 1], + right) to C (rad)."""
    steer_ki: float = 0.05
    """Integral gain (rad/s per unit moment)."""
    steer_limit: float = 0.35
    """|C| bound (rad); also bounds the integral (anti-windup)."""
    speed_kp: float = 1.0
    """Relative change of omega per metre of estimated distance error."""
    reference_share: float = 0.02
    """Share of red pixels in the image when the target is at the desired distance."""
    desired_distance: float = 4.0
    """The distance to keep (m)."""


class GaitEquationController:
    """The paper's gait-equation baseline, with a PI steering loop and a pixel-count speed loop.

    Works on any image size: the paper's 128 x 80 frame, or a (1, 32) row. A pixel is "red" when its red
    intensity under the colour model is above zero. The distance estimate assumes the red area falls
    with the square of the distance: d ~ desired_distance * sqrt(reference_share / share).
    """

    name = "gait_equation"

    def __init__(
        self,
        params: GaitParams = GaitParams(),
        colour_model: ColourModel = ColourModel(),
        interface: PolicyInterface = POLICY_INTERFACE,
    ):
        self.params = params
        self.colour_model = colour_model
        self.interface = interface
        self.reset()

    def reset(self) -> None:
        self._phase = 0.0
        self._integral = 0.0
        self._bias = 0.0
        self._omega = self.params.omega_nominal
        self._last_t: float | None = None

    def perceive(self, frame_bgr: np.ndarray) -> tuple[float, float] | None:
        """(horizontal moment in [-1, 1], + is right of centre; red pixel share) or None if no red."""
        inten = red_intensity(frame_bgr, self.colour_model)
        mask = inten > 0.0
        count = int(mask.sum())
        if count == 0:
            return None
        w = inten.shape[1]
        cols = np.nonzero(mask)[1]
        weights = inten[mask]
        centroid = float((cols * weights).sum() / weights.sum())
        moment = (centroid + 0.5 - w / 2) / (w / 2)
        return moment, count / mask.size

    def act(self, sensed: Sensed) -> np.ndarray:
        p = self.params
        dt = self.interface.control_period_s if self._last_t is None else max(0.0, sensed.time_s - self._last_t)
        self._last_t = sensed.time_s
        seen = self.perceive(sensed.frame_bgr)
        if seen is not None:
            moment, share = seen
            self._integral = float(np.clip(self._integral + moment * dt, -p.steer_limit / max(p.steer_ki, 1e-9), p.steer_limit / max(p.steer_ki, 1e-9)))
            self._bias = float(np.clip(p.steer_kp * moment + p.steer_ki * self._integral, -p.steer_limit, p.steer_limit))
            distance = p.desired_distance * math.sqrt(p.reference_share / share)
            self._omega = float(np.clip(p.omega_nominal * (1 + p.speed_kp * (distance - p.desired_distance)), 0.0, p.omega_max))
        self._phase += self._omega * dt
        n = self.interface.num_joints
        m = np.arange(n)
        envelope = (m + 1) / n * p.shape_x + p.shape_y
        targets = envelope * p.amplitude * np.sin(self._phase - p.spatial_freq * m) + self._bias
        lim = self.interface.joint_limit_rad
        return np.clip(targets, -lim, lim)
