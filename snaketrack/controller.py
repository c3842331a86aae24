"""Controllers: given what the robot senses, return joint targets.

Every controller in the project has this shape, in training evaluation and in the deploy loop alike:
:meth:`Controller.reset` at the start of a run, then :meth:`Controller.act` once per control period with a
:class:`Sensed` bundle, returning joint targets in radians (head to tail).

- :class:`GaitEquationController`: the paper's baseline (section 4), a serpentine gait equation whose
  steering bias C comes from a PI controller on the target pixels' horizontal moment and whose wave speed
  comes from the target's pixel count (the distance proxy).
- :class:`PacedGaitController`: the same gait and steering with the speed loop on the wave's amplitude at a
  fixed frequency (a PI loop with a stop threshold), which holds 4 m at most target paces from standing to
  0.45 m/s; a behaviour-cloning teacher for the recipe (``CloneStage.teacher_gait = "paced"``).
- The ONNX policy (``snaketrack.onnx_policy.OnnxPolicyController``) builds the policy's
  observation from the same bundle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from snaketrack.calibration_file import default_colour_model
from snaketrack.colour_model import ColourModel, target_mask
from snaketrack.interface import PAPER_INTERFACE, PolicyInterface
from snaketrack.policy_file import HEAD_SPEED_SOURCE_DEFAULT
from snaketrack.task import TASK


@dataclass(frozen=True)
class Sensed:
    """What the robot senses at one control tick.

    Attributes:
        time_s: seconds since the run started.
        joint_pos: joint angles (rad), shape (num_joints,), head to tail.
        joint_vel: joint angular velocities (rad/s), shape (num_joints,).
        head_speed: head module velocity along its heading (m/s).
        frame_bgr: the head camera's frame, uint8 BGR, shape (H, W, 3); None when the camera delivers only
            `target_mask` (the simulator's ray-cast row).
        target_mask: the frame already classified: per-pixel target coverage in [0, 1], shape (H, W), or the
            sampled row's cells, shape (1, 32); None: the controller classifies `frame_bgr` with its colour
            model.
    """

    time_s: float
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    head_speed: float
    frame_bgr: np.ndarray | None
    target_mask: np.ndarray | None = None

    def mask(self, colour_model: ColourModel) -> np.ndarray:
        """The target mask: `target_mask` when given, else `frame_bgr` through `colour_model`."""
        if self.target_mask is not None:
            return np.asarray(self.target_mask, dtype=np.float32)
        if self.frame_bgr is None:
            raise ValueError("Sensed has neither a frame nor a target mask; the camera gave nothing")
        return target_mask(self.frame_bgr, colour_model)


class Controller(Protocol):
    """Anything that maps what the robot senses to joint targets."""

    name: str

    def reset(self) -> None:
        """Forget all internal state; called before each run."""

    def act(self, sensed: Sensed) -> np.ndarray:
        """Joint targets (rad), shape (num_joints,), head to tail."""


def controller_head_speed(controller: Controller) -> str:
    """The head-speed source a controller is to be given: the one a policy trained on (its
    ``head_speed_source``), else the simulator's velocimeter (what every earlier policy trained on).
    The evaluation env and the deploy loop on the simulated robot both ask this."""
    return getattr(controller, "head_speed_source", HEAD_SPEED_SOURCE_DEFAULT)


@dataclass(frozen=True)
class GaitParams:
    """Parameters of the gait equation alpha(m, t) = (m/M x + y) A sin(phi(t) - lambda m) + C.

    The phase phi advances at omega (rad/s), set by the speed controller; the wave travels head to tail,
    which drives the snake forward. Angles in rad.

    The defaults (rounded to 4 digits) are the result of a gain search on random tracks only, never the
    test tracks (its code and report are in the repository's ``lab/``). The two reference
    coverages were measured with the snake at rest and the ball 4 m straight ahead, with the red-intensity
    row the search ran on; the target-coverage row gives 0.00137 (128 x 80 frame through the shipped
    classifier) and 0.0208 (ray-cast row), within 5%, so they were kept.
    """

    amplitude: float = 0.5361
    """A: serpentine amplitude (rad)."""
    spatial_freq: float = 0.4708
    """lambda: phase lag between neighbouring joints (rad)."""
    omega_nominal: float = 2.993
    """Temporal frequency (rad/s) when the target is at the desired distance."""
    omega_max: float = 5.907
    """Upper bound on the temporal frequency (rad/s)."""
    shape_x: float = -0.2274
    """x: amplitude growth along the body."""
    shape_y: float = 1.0
    """y: constant amplitude factor."""
    steer_kp: float = 0.6620
    """Proportional gain from the target's horizontal moment (in [-1, 1], + right) to C (rad)."""
    steer_ki: float = 0.01094
    """Integral gain (rad/s per unit moment)."""
    steer_limit: float = 0.6385
    """|C| bound (rad); also bounds the integral (anti-windup)."""
    speed_kp: float = 0.5548
    """Relative change of omega per metre of estimated distance error."""
    speed_filter_s: float = 0.0
    """Time constant (s) of the first-order low-pass on the distance estimate; 0 turns the filter off.
    The search chose 0.0062 s, below the 0.05 s control period, which is the same as off: smoothing the
    flickering target area delayed the speed loop more than it helped."""
    reference_coverage: float = 0.0013
    """Target coverage (mean of the target mask over the frame) of a full image (e.g. 128 x 80) when the
    target is at the desired distance. Coverage falls with the square of the distance."""
    reference_coverage_row: float = 0.021
    """Target coverage of the sampled row alone (shape (1, W), the ray-cast row) at the desired distance.
    While the ball is taller than the row, its coverage falls with the distance itself."""
    desired_distance: float = TASK.desired_distance_m
    """The distance to keep (m)."""
    coverage_cos_power: float = 0.0
    """p: the target coverage is multiplied by cos(theta) ** p before the distance estimate, theta the target's
    angle off the optical axis (from the horizontal moment). A pinhole camera images an off-axis ball wider
    (by 1 / cos(theta) ** 2), so the uncorrected estimate reads it as nearer. 0 is the paper's baseline;
    1 is the behaviour-cloning teacher of ``snaketrack.train.pretrain --teacher-cos-power 1``, which on
    random tracks 11-13 and 21-25 (constant pace, 1500 steps) cut the ATE by 29-30% (p = 2 was worse than
    0 there; the moment of a ball 1-2 pixels wide is itself noisy)."""


def serpentine_wave(
    params: GaitParams, phase: float, num_joints: int, amplitude: float | None = None
) -> np.ndarray:
    """The gait equation's travelling wave at `phase` (rad), without the steering bias C: joint angles (rad),
    shape (num_joints,), head to tail. `amplitude` (rad) replaces ``params.amplitude`` when given."""
    m = np.arange(num_joints)
    envelope = (m + 1) / num_joints * params.shape_x + params.shape_y
    a = params.amplitude if amplitude is None else amplitude
    return envelope * a * np.sin(phase - params.spatial_freq * m)


class GaitEquationController:
    """The paper's gait-equation baseline, with a PI steering loop and a target-area speed loop.

    Works on any image size: the paper's 128 x 80 frame, or a (1, 32) row. The target's "share" is its
    coverage, the mean of the target mask over the frame (a pixel the classifier marks counts 1; a cell of
    the ray-cast row its covered fraction), which is the paper's red pixel count made insensitive to pixel
    size. The distance
    estimate is d = desired_distance * (reference / coverage) ** (1 / k), k = 2 for a full image and k = 1
    for a single row, low-passed with ``speed_filter_s``.

    Attributes:
        camera: the env camera source this controller is meant for ("render": the paper's 128 x 80 frame).
    """

    name = "gait_equation"

    def __init__(
        self,
        params: GaitParams = GaitParams(),
        colour_model: ColourModel | None = None,
        interface: PolicyInterface = PAPER_INTERFACE,
        camera: str = "render",
    ):
        self.params = params
        self.colour_model = colour_model if colour_model is not None else default_colour_model()
        self.interface = interface
        self.camera = camera
        self._half_fov_tan = math.tan(math.radians(interface.camera.fovx_deg) / 2)
        self.reset()

    def reset(self) -> None:
        self._phase = 0.0
        self._integral = 0.0
        self._bias = 0.0
        self._omega = self.params.omega_nominal
        self._distance: float | None = None
        self._last_t: float | None = None

    def perceive(self, mask: np.ndarray) -> tuple[float, float] | None:
        """(horizontal moment in [-1, 1], + is right of centre; coverage in [0, 1]) or None if no target.

        Args:
            mask: per-pixel target coverage in [0, 1], shape (H, W) (see :meth:`Sensed.mask`).
        """
        inten = np.asarray(mask, dtype=np.float32)
        seen = inten > 0.0
        if not seen.any():
            return None
        w = inten.shape[1]
        cols = np.nonzero(seen)[1]
        weights = inten[seen]
        centroid = float((cols * weights).sum() / weights.sum())
        moment = (centroid + 0.5 - w / 2) / (w / 2)
        return moment, float(inten.mean())

    def estimate_distance(self, coverage: float, rows: int) -> float:
        """Distance (m) from the target coverage of a frame with `rows` rows (see the class docstring)."""
        p = self.params
        if rows == 1:
            return p.desired_distance * p.reference_coverage_row / coverage
        return p.desired_distance * math.sqrt(p.reference_coverage / coverage)

    def act(self, sensed: Sensed) -> np.ndarray:
        p = self.params
        dt = (
            self.interface.control_period_s
            if self._last_t is None
            else max(0.0, sensed.time_s - self._last_t)
        )
        self._last_t = sensed.time_s
        self.sense(sensed.mask(self.colour_model), dt)
        self._phase += self._omega * dt
        targets = serpentine_wave(p, self._phase, self.interface.num_joints, self._amplitude()) + self._bias
        lim = self.interface.joint_limit_rad
        return np.clip(targets, -lim, lim)

    def sense(self, mask: np.ndarray, dt: float) -> None:
        """One tick's perception: the steering bias and the speed loop from the target `mask` ((H, W) in
        [0, 1]; (1, 32) for the row), `dt` (s) after the previous tick. Nothing changes without a target."""
        p = self.params
        seen = self.perceive(mask)
        if seen is not None:
            moment, coverage = seen
            if p.coverage_cos_power:
                off_axis = math.atan(moment * self._half_fov_tan)
                coverage *= math.cos(off_axis) ** p.coverage_cos_power
            i_lim = p.steer_limit / max(p.steer_ki, 1e-9)
            self._integral = float(np.clip(self._integral + moment * dt, -i_lim, i_lim))
            self._bias = float(
                np.clip(p.steer_kp * moment + p.steer_ki * self._integral, -p.steer_limit, p.steer_limit)
            )
            raw = self.estimate_distance(coverage, mask.shape[0])
            if self._distance is None or p.speed_filter_s <= 0:
                self._distance = raw
            else:
                self._distance += min(1.0, dt / p.speed_filter_s) * (raw - self._distance)
            self._update_speed(self._distance - p.desired_distance, dt)

    def _update_speed(self, error: float, dt: float) -> None:
        """The speed loop, given the distance estimate's error (m, + too far) and the tick's `dt` (s): the
        wave's frequency rises in proportion to the error, from the nominal one."""
        p = self.params
        self._omega = float(np.clip(p.omega_nominal * (1 + p.speed_kp * error), 0.0, p.omega_max))

    def _amplitude(self) -> float | None:
        """The wave's amplitude (rad) this tick; None: ``params.amplitude``."""
        return None


@dataclass(frozen=True)
class PacedSpeedLoop:
    """The speed loop of :class:`PacedGaitController`: amplitude A = A0 + kp e + ki * integral(e dt) (rad),
    e the distance estimate's error (m, + too far), clipped to [0, ``amplitude_max``] and set to 0 below
    ``amplitude_stop``; the wave's frequency is fixed.

    Why the amplitude: at a fixed frequency the gait's steady speed rises monotonically with its amplitude
    (open loop on a straight line, 3 rad/s: amplitude 0.2 rad 0.09 m/s, 0.3 rad 0.22, 0.4 rad 0.48), while
    at the tuned amplitude a higher frequency does not make it faster (0.54 rad: 1.41 m/s at 3 rad/s, 0.77
    at 4 rad/s), so the tuned baseline's frequency loop cannot keep up at 0.45 m/s. The stop threshold ends
    the creep of a wave too small to carry the body, so a standing target is held instead of run at.

    The defaults ("loop 2", the loop :class:`PacedLoopIntegral` runs for ``PolicyInterface.speed_loop`` 2)
    come from a random search over the gains on validation random tracks at constant pace and a search of
    kp, ki, A0 and the rate term kd after it (validation tracks 2001-2004 only; the search code is in the
    repository's ``lab/``). On the validation "mixed" tracks in the test report's protocol the loop keeps a
    std of 0.15-0.21 m and 0.14-0.37x the paper baseline's ATE, and on the validation pace runs it meets the
    pace bar on 16 of 16 (``reports/baseline/paced_teacher.md``).
    """

    omega: float = 4.268
    """Temporal frequency of the wave (rad/s), fixed."""
    amplitude_at_desired: float = 0.123
    """A0: amplitude (rad) at the desired distance with the integral at 0."""
    amplitude_kp: float = 0.478
    """kp: rad of amplitude per metre of distance error."""
    amplitude_ki: float = 0.0122
    """ki: rad of amplitude per metre-second of distance error."""
    amplitude_max: float = 0.641
    """Upper bound of the amplitude (rad); also bounds the integral (anti-windup)."""
    amplitude_stop: float = 0.186
    """Below this amplitude (rad) the wave is turned off (the snake halts)."""
    amplitude_start: float = 0.35
    """A halted wave starts again when the loop's amplitude reaches this (rad); above ``amplitude_stop``, so
    that the distance estimate's noise (about 9% per tick) does not kick a halted snake forward. Loop 1
    used 0.3; with loop 2's gains, 0.3 let the noise creep a standing target's follower in to 3.63-3.79 m on
    two of four validation tracks, and 0.35 holds it at 3.83-3.98 m (0.4: the same; ``paced_teacher.md``)."""
    amplitude_kd: float = 0.836
    """kd: rad of amplitude per m/s of the distance estimate's rate of change (+ the target pulls away), the
    rate taken from the error low-passed with ``rate_filter_s`` and low-passed again. It answers a target
    that starts, speeds up or stops before the error has grown, which the PI loop alone cannot: the start
    from rest fell 1.0-1.2 m behind a target leaving at 0.3 m/s (``reports/baseline/paced_teacher.md``)."""
    rate_filter_s: float = 0.963
    """Time constant (s) of both first-order low-passes of the rate term (the error's, then its rate's)."""


PACED_GAIT_PARAMS = GaitParams(coverage_cos_power=1.0, steer_kp=0.471, steer_ki=0.0139)
"""The paced gait's wave and steering: the tuned baseline's, with the perspective-corrected distance estimate
and the steering gains of the search that gave paced loop 2 (``reports/baseline/paced_teacher.md``)."""


class PacedGaitController(GaitEquationController):
    """The gait equation with the steering of :class:`GaitEquationController` and the amplitude speed loop
    of :class:`PacedSpeedLoop`, for a target at any pace: a behaviour-cloning teacher (the recipe's
    ``CloneStage.teacher_gait = "paced"``). The distance estimate is the perspective-corrected one
    (``coverage_cos_power`` 1) on the ray-cast row."""

    name = "paced_gait"

    def __init__(
        self,
        loop: PacedSpeedLoop = PacedSpeedLoop(),
        params: GaitParams = PACED_GAIT_PARAMS,
        colour_model: ColourModel | None = None,
        interface: PolicyInterface = PAPER_INTERFACE,
        camera: str = "raycast",
    ):
        self.loop = loop
        super().__init__(params, colour_model, interface, camera)

    def reset(self) -> None:
        super().reset()
        self._omega = self.loop.omega
        self._integral_amplitude = 0.0
        self._amplitude_now = self.loop.amplitude_at_desired
        self._smoothed_error: float | None = None
        self._error_rate = 0.0

    def _update_rate(self, error: float, dt: float) -> None:
        """The rate term's state: the error low-passed, then its rate of change (m/s) low-passed."""
        q = self.loop
        if q.amplitude_kd == 0.0:
            return
        if self._smoothed_error is None:
            self._smoothed_error = error
        gain = min(1.0, dt / q.rate_filter_s)
        previous = self._smoothed_error
        self._smoothed_error += gain * (error - previous)
        if dt > 0:
            self._error_rate += gain * ((self._smoothed_error - previous) / dt - self._error_rate)

    def _update_speed(self, error: float, dt: float) -> None:
        q = self.loop
        self._update_rate(error, dt)
        halted = self._amplitude_now == 0.0
        if not halted:
            # held while halted: the row's distance estimate is biased at rest (+0.03 to +0.23 m for a ball
            # 3.9 m away), and integrating that bias restarts a snake that should stay put
            self._integral_amplitude = float(
                np.clip(
                    self._integral_amplitude + q.amplitude_ki * error * dt, -q.amplitude_max, q.amplitude_max
                )
            )
        a = q.amplitude_at_desired + q.amplitude_kp * error + self.memory_amplitude
        a = float(np.clip(a, 0.0, q.amplitude_max))
        if a < (q.amplitude_start if halted else q.amplitude_stop):
            # Halted: the wave is off and its phase waits at 0, so that every restart from rest begins with
            # the same joint targets, as the run's start does. A clone sees only the body: were the phase
            # to run on while the body is straight, the teacher's first targets after a stop would be a wave
            # of any phase, whose mean (what a clone learns) is no wave at all.
            self._amplitude_now, self._omega, self._phase = 0.0, 0.0, 0.0
        else:
            self._amplitude_now, self._omega = a, q.omega

    def _amplitude(self) -> float:
        return self._amplitude_now

    @property
    def integral_amplitude(self) -> float:
        """The speed loop's integral term (rad), ``amplitude_ki`` x the integral of the distance error."""
        return self._integral_amplitude

    @property
    def memory_amplitude(self) -> float:
        """The part of the amplitude (rad) that the current error does not give: the integral term plus the
        rate term (``amplitude_kd`` x the filtered rate). The amplitude is A0 + kp e + this, clipped."""
        return self._integral_amplitude + self.loop.amplitude_kd * self._error_rate


class PacedLoopIntegral:
    """The memory of :class:`PacedGaitController`'s speed loop (rad: its integral plus its rate term), run on the
    target row alone: a policy input (``PolicyInterface.loop_integral``) that the env, the ONNX runner and so the deploy loop
    compute with this one class.

    Why: a behaviour clone of the paced teacher cannot carry the loop's integral. Its increments are about
    0.0002 rad per tick (``amplitude_ki`` x error x 0.05 s), two orders below the clone's error per tick, so
    the clone's amplitude regresses towards the mean and it lags in proportion to the pace: 3.55-3.87 m
    standing, 4.40-4.50 m at 0.45 m/s. Given this state as an input, the same network on the same
    demonstrations fitted to a validation MSE of 0.0004 (against 0.0022) and held 3.84-4.05 m at every pace,
    7 of 8 validation runs within the pace bar against 3. The state depends on the row's history only (the loop's distance estimate, its halt and its
    restart), not on what the policy commands, so it is the teacher's own integral along the teacher's
    rollouts.

    The loop's rate term has filters that are state too; the input is the loop's whole memory, the
    integral plus the rate term, so that the amplitude is A0 + kp e + the input.
    """

    def __init__(self, interface: PolicyInterface = PAPER_INTERFACE, loop: PacedSpeedLoop | None = None):
        """`loop` None: the paced gait's speed loop (:class:`PacedSpeedLoop`'s defaults, loop 2)."""
        loop = PacedSpeedLoop() if loop is None else loop
        self._controller = PacedGaitController(loop, interface=interface)
        self._dt = interface.control_period_s

    def reset(self) -> None:
        self._controller.reset()

    @property
    def value(self) -> float:
        """The loop's memory (rad) after the latest row (:attr:`PacedGaitController.memory_amplitude`: the
        integral, plus the rate term in loop 2); 0 after :meth:`reset`."""
        return self._controller.memory_amplitude

    def update(self, row: np.ndarray) -> float:
        """The loop's memory (rad) after this tick's target `row` ((32,) coverage in [0, 1]), one control
        period after the previous one."""
        self._controller.sense(np.asarray(row, dtype=np.float32).reshape(1, -1), self._dt)
        return self.value


class RandomController:
    """The random policy: raw actions drawn uniformly from the action range every tick, mapped to joint
    targets as a policy's are. The floor of every comparison: what tracking a policy gets for nothing.
    Seeded, so one run is the same every time."""

    name = "random"
    camera = "raycast"

    def __init__(self, seed: int = 0, interface: PolicyInterface = PAPER_INTERFACE):
        self.seed = seed
        self.interface = interface
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def act(self, sensed: Sensed) -> np.ndarray:
        I = self.interface  # noqa: E741 - the interface, as elsewhere
        raw = self._rng.uniform(I.action_low, I.action_high, I.num_joints)
        return I.action_to_joint_targets(raw)
