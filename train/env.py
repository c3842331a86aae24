"""``SnakeTracking-v0``: follow the red ball with the head camera, keeping 4 m away (Bing et al. 2020).

Observation: the 49 values of :data:`snaketrack.interface.PAPER_INTERFACE` (joint angles and
velocities, head speed, and the sampled camera row's 32 cells, each the share of it the target covers:
exact from the ray-cast camera, or the rendered frame through the calibrated colour classifier; under
domain randomization the row is corrupted by :mod:`snaketrack.train.perception_noise`). Action: 8 values in [-1.5, 1.5],
mapped linearly to joint targets in [-90, 90] deg. The policy acts every 0.05 s. With
``EnvConfig.interface`` :data:`snaketrack.interface.SPEED_LOOP_INTERFACE` the observation has 58 values:
the previous action and then the paced gait's speed-loop memory, run on the observed row, follow the row,
and the joint targets pass the interface's deadband. With :data:`snaketrack.interface.GAIT_INTERFACE` the
action is 2 values in [-1, 1] that drive the gait generator (:class:`snaketrack.interface.GaitRunner`), and
the observation has 85 values: the row's average (:class:`snaketrack.interface.RowAverage`), the gait's phase
and its previous level and bias follow the row.

One control step, in this order (docs/reference.md section 6):

1. the target moves along its track (its pace rule sees the head's current position);
2. ``d_before`` is measured;
3. the joint targets are applied (after the episode's control latency) and the physics steps;
4. ``d_after`` is measured, the camera row is taken.

So the reward ``(|d_t - d_before| - |d_t - d_after|) / d_r`` credits only the robot's own motion. Three
optional shaping terms (:class:`RewardConfig`, off by default) pay for small distance and bearing errors,
and for a distance held within a few tenths of a metre of d_t.

``terminated``: the target has not covered any cell of the sampled row (before perception noise) for
``lost_after_s`` seconds. ``truncated``: the step limit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import gymnasium as gym
import numpy as np

from snaketrack.calibration_file import default_colour_model
from snaketrack.colour_model import ColourModel, coverage_row, target_mask
from snaketrack.controller import PacedLoopIntegral
from snaketrack.hardware.head_speed import KinematicHeadSpeed
from snaketrack.hardware.robot_description import SnakeSpec
from snaketrack.interface import PAPER_INTERFACE, GaitRunner, PolicyInterface, RowAverages
from snaketrack.sim.robot import SimRobot
from snaketrack.sim.scene import SceneSpec
from snaketrack.sim.tracks import PaceRule, TargetPacer, make_track, start_point
from snaketrack.task import TASK
from snaketrack.train.perception_noise import RowCorruptor
from snaketrack.train.randomization import DomainRandomization, PhysicsRandomizer, nominal_draw, sample

CAMERA_SOURCES = ("raycast", "render")
HEAD_SPEED_SOURCES = ("velocimeter", "kinematic")


@dataclass(frozen=True)
class RewardConfig:
    """The reward: the paper's distance-change term, plus two optional shaping terms (weight 0: the paper).

    The paper's term pays the robot's own motion toward d_t, so once the robot is beyond d_t every step
    forward earns the same whatever the distance: it does not say *where* to stay. ``keep_weight`` adds a
    per-step term that is largest at d_t and ``bearing_weight`` one that is largest with the target centred,
    the two factors of the paper's ATE metric. Both are positive inside the 2-6 m band and the 60 deg cone,
    so that losing the target (which ends the episode) never pays.
    """

    target_distance: float = TASK.desired_distance_m
    """d_t (m): the distance to keep."""
    distance_radius: float = 2.0
    """d_r (m): normaliser, the distance from d_t to d_min and d_max."""
    keep_weight: float = 0.0
    """Weight of reward_keep = 1 - |d_after - d_t| / d_r per step."""
    bearing_weight: float = 0.0
    """Weight of reward_bearing = 1 - |bearing error| / bearing_max per step."""
    bearing_max_deg: float = 60.0
    """phi_max (deg), as in the paper's ATE."""
    hold_weight: float = 0.0
    """Weight of reward_hold = exp(-((d_after - d_t) / hold_width_m)^2 / 2) per step: a term that pays
    little beyond a few tenths of a metre from d_t and much at d_t, where the keep term's slope is the same
    at every distance. The learned recipe leaves it at 0 (``docs/learned_policy.md``)."""
    hold_width_m: float = 0.25
    """sigma (m) of the hold term's Gaussian."""

    def __post_init__(self):
        if not self.hold_width_m > 0.0:
            raise ValueError(f"hold_width_m must be > 0 m, got {self.hold_width_m}")


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines one SnakeTracking-v0 setting."""

    track: str = "random"
    """Track name (see ``snaketrack.sim.tracks.TRACKS``)."""
    track_seed: int | None = None
    """Seed of the track; None draws a new one every episode from the env's generator."""
    pace: PaceRule = field(default_factory=PaceRule)
    """How the target moves (its speed is overridden by randomization when that is on)."""
    max_steps: int = 1000
    """Step limit (truncation): 1000 for training, 3000 for evaluation."""
    lost_after_s: float = TASK.lost_after_s
    """Seconds without any target pixel in view after which the episode terminates."""
    target_start_distance: float = TASK.desired_distance_m
    """The target starts this far (m) ahead of the head."""
    target_start_bearing: float = 0.0
    """... and this far (rad, + left) off the +x axis, the straight robot's heading (0: dead ahead)."""
    camera: str = "raycast"
    """"raycast" (fast) or "render" (MuJoCo offscreen render at render_size)."""
    render_size: tuple[int, int] = (128, 80)
    """(width, height) of the rendered head-camera frame for camera="render"."""
    head_speed: str = "velocimeter"
    """Where the head-speed observation comes from: "kinematic", the estimate from the (noisy) joint angles
    and velocities that the robot's deploy loop computes (:mod:`snaketrack.hardware.head_speed`), or
    "velocimeter", the simulator's exact sensor plus the randomization's ``head_speed_noise`` (a sensor the
    robot does not have)."""
    initial_joint_noise: float = 0.05
    """Half-width (rad) of the uniform noise on the initial joint angles."""
    settle_s: float = 0.0
    """Seconds the robot holds its initial joint angles, the target still, before the first observation:
    the deploy loop's start-up ramp holds the robot like this (with ``initial_joint_noise=0``, the loop's
    straight start). 0: the episode starts at once from the placed robot."""
    interface: PolicyInterface = PAPER_INTERFACE
    """What the policy observes and how its action becomes joint targets (one of
    :data:`snaketrack.interface.SUPPORTED_INTERFACES`). With a previous-command input, that input holds the
    action the env was stepped with, clipped to the action range (at reset, the command the servos hold:
    the initial joint angles)."""
    randomization: DomainRandomization | None = None
    """Domain randomization; None (off) for evaluation."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    snake: SnakeSpec = field(default_factory=SnakeSpec)
    scene: SceneSpec = field(default_factory=SceneSpec)
    colour_model: ColourModel = field(default_factory=default_colour_model)
    """The per-pixel target classifier of the rendered camera; by default the calibration shipped for the
    simulated camera."""

    def __post_init__(self):
        if self.camera not in CAMERA_SOURCES:
            raise ValueError(f"unknown camera source {self.camera!r}; choose one of {CAMERA_SOURCES}")
        if self.head_speed not in HEAD_SPEED_SOURCES:
            raise ValueError(
                f"unknown head-speed source {self.head_speed!r}; choose one of {HEAD_SPEED_SOURCES}"
            )
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if not self.settle_s >= 0.0:
            raise ValueError(f"settle_s must be >= 0 s, got {self.settle_s}")


def reward_terms(
    d_before: float, d_after: float, bearing_after: float, cfg: RewardConfig
) -> dict[str, float]:
    """The reward's named terms (distances in m, bearing in rad); the step reward is their sum."""
    dt, dr = cfg.target_distance, cfg.distance_radius
    return {
        "reward_distance": (abs(dt - d_before) - abs(dt - d_after)) / dr,
        "reward_keep": cfg.keep_weight * (1.0 - abs(d_after - dt) / dr),
        "reward_bearing": cfg.bearing_weight * (1.0 - abs(bearing_after) / math.radians(cfg.bearing_max_deg)),
        "reward_hold": cfg.hold_weight * math.exp(-0.5 * ((d_after - dt) / cfg.hold_width_m) ** 2),
    }


class SnakeTrackingEnv(gym.Env):
    """The tracking task. See the module docstring for the step order, reward and episode ends."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        config: EnvConfig = EnvConfig(),
        render_mode=None,
        **overrides,
    ):
        if overrides:
            config = replace(config, **overrides)
        self.config = config
        interface = self.interface = config.interface
        self.render_mode = render_mode
        self.robot = SimRobot(config.snake, config.scene, interface)
        self._randomizer = PhysicsRandomizer(self.robot.model, config.snake)
        self._camera = None
        self._viewer = None
        self.dt = interface.control_period_s
        self._gait = GaitRunner(interface) if interface.gait is not None else None
        self._row_averages = RowAverages(interface)
        low, high = (-1.0, 1.0) if self._gait is not None else (interface.action_low, interface.action_high)
        self.action_space = gym.spaces.Box(low, high, shape=(interface.action_size,), dtype=np.float32)
        low = np.full(interface.obs_size, -np.inf, dtype=np.float32)
        high = np.full(interface.obs_size, np.inf, dtype=np.float32)
        row = interface.obs_slice("target_row")
        low[row], high[row] = 0.0, 1.0
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._lost_limit = max(1, round(config.lost_after_s / self.dt))
        self._kinematic_speed = KinematicHeadSpeed(config.snake) if config.head_speed == "kinematic" else None
        self._loop_integral = PacedLoopIntegral(interface) if interface.loop_integral else None

    # -- camera -------------------------------------------------------------------------------------
    def _make_camera(self):
        from snaketrack.sim.cameras import RayCastRowCamera, RenderedCamera

        if self.config.camera == "raycast":
            return RayCastRowCamera(self.robot.model, self.interface.camera)
        w, h = self.config.render_size
        return RenderedCamera(self.robot.model, w, h)

    @property
    def camera(self):
        """The head-camera source, made on first use (the renderer needs an OpenGL context)."""
        if self._camera is None:
            self._camera = self._make_camera()
        return self._camera

    def camera_frame(self) -> np.ndarray:
        """The head camera's current output: the BGR frame (render) or the row's coverage (1, 32) (raycast)."""
        return self.camera.frame(self.robot.data)

    # -- gym API --------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        cfg, rng = self.config, self.np_random
        if cfg.randomization is not None:
            draw = sample(cfg.randomization, rng, cfg.snake, cfg.scene, episode_s=cfg.max_steps * self.dt)
        else:
            draw = nominal_draw(cfg.snake, cfg.scene, cfg.pace.speed)
        self.draw = draw
        self._randomizer.apply(draw)
        self._corrupt_row = RowCorruptor(draw.perception, rng)
        options = options or {}
        track_name = options.get("track", cfg.track)
        track_seed = options.get("track_seed", cfg.track_seed)
        if track_seed is None:
            track_seed = int(rng.integers(2**31))
        self.track = make_track(track_name, track_seed)
        n = self.interface.num_joints
        q0 = rng.uniform(-cfg.initial_joint_noise, cfg.initial_joint_noise, size=n)
        self.robot.reset(joint_pos=q0)
        origin = start_point(self.robot.head_xy(), cfg.target_start_distance, cfg.target_start_bearing)
        self.pacer = TargetPacer(
            self.track, origin, replace(cfg.pace, speed=draw.target_speed), profile=draw.speed_profile
        )
        if self._kinematic_speed is not None:
            self._kinematic_speed.reset()
        if self._loop_integral is not None:
            self._loop_integral.reset()
        if self._gait is not None:
            self._gait.reset()
        self._row_averages.reset()
        self.robot.set_target(self.pacer.pose()[0])
        for _ in range(round(cfg.settle_s / self.dt)):  # the servos hold q0, the target stands
            self.robot.step()
        self._pending = deque([q0] * draw.latency_steps, maxlen=draw.latency_steps + 1)
        self._last_targets = q0.copy()
        self._previous_command = self.interface.joint_targets_to_action(q0).astype(np.float32)
        self._steps = 0
        self._unseen = 0
        self._last_row = self._target_row()
        obs = self._observation()
        info = self._info(*self.robot.distance_and_bearing())
        info.update(
            randomization=draw.to_dict(),
            track=track_name,
            track_seed=track_seed,
            latency_steps=draw.latency_steps,
        )
        return obs, info

    def step(self, action):
        cfg = self.config
        robot = self.robot
        # 1. the target moves
        self.pacer.advance(self.dt, robot.head_xy())
        robot.set_target(self.pacer.pose()[0])
        d_before, _ = robot.distance_and_bearing()
        # 2. the robot acts, after the control latency
        if self._gait is not None:
            targets = self._gait.act(action)
        else:
            targets = self.interface.action_to_joint_targets(action)
        if not np.isfinite(targets).all():
            raise ValueError(f"action has non-finite values: {action}")
        self._previous_command = self.interface.joint_targets_to_action(targets).astype(np.float32)
        self._pending.append(targets)
        if len(self._pending) > self.draw.latency_steps:
            self._last_targets = self._pending.popleft()
        robot.set_joint_targets(self._last_targets)
        robot.step()
        if self._gait is not None:
            self._gait.advance()
        d_after, bearing_after = robot.distance_and_bearing()
        terms = reward_terms(d_before, d_after, bearing_after, cfg.reward)
        reward = sum(terms.values())
        self._steps += 1
        self._last_row = self._target_row()
        self._unseen = 0 if self._visible else self._unseen + 1
        terminated = self._unseen >= self._lost_limit
        truncated = self._steps >= cfg.max_steps
        info = self._info(d_after, bearing_after)  # the state d_after was measured in
        info.update(terms)
        info["d_before"], info["d_after"] = d_before, d_after
        return self._observation(), reward, terminated, truncated, info

    def _target_row(self) -> np.ndarray:
        """This step's observed row; records the frame, the mask and whether the target was truly in view."""
        out = self.camera_frame()
        if self.config.camera == "raycast":
            self._last_frame, mask = None, out
        else:
            self._last_frame, mask = out, target_mask(out, self.config.colour_model)
        exact = coverage_row(mask, self.interface.camera)
        self._visible = bool(exact.max() > 0.0)
        row = self._corrupt_row(exact)
        self._last_mask = row[None, :] if self._corrupt_row.active or mask.shape[0] == 1 else mask
        return row

    @property
    def last_frame(self) -> np.ndarray | None:
        """The BGR frame the latest observation's row was taken from (render), None for the ray-cast row."""
        return self._last_frame

    @property
    def last_mask(self) -> np.ndarray:
        """The target mask the latest observation's row was taken from: (H, W) in [0, 1] from the rendered
        frame's classifier, or the row itself, (1, 32), from the ray-cast camera or after perception noise."""
        return self._last_mask

    def _observation(self) -> np.ndarray:
        draw, rng = self.draw, self.np_random
        n = self.interface.num_joints
        q, qd = self.robot.joint_pos(), self.robot.joint_vel()
        if draw.joint_pos_noise:
            q = q + rng.normal(0, draw.joint_pos_noise, n)
            qd = qd + rng.normal(0, draw.joint_vel_noise, n)
        if self._kinematic_speed is not None:
            v = self._kinematic_speed.update(q, qd)
        else:
            v = self.robot.head_speed()
            if draw.head_speed_noise:
                v = v + rng.normal(0, draw.head_speed_noise)
        parts = {"joint_pos": q, "joint_vel": qd, "head_speed": v, "target_row": self._last_row}
        if self.interface.previous_command:
            parts["previous_command"] = self._previous_command
        if self._loop_integral is not None:
            parts["loop_integral"] = self._loop_integral.update(self._last_row)
        parts.update(self._row_averages.update(self._last_row))
        if self._gait is not None:
            parts.update(self._gait.observation_parts())
        return self.interface.pack_observation(parts)

    def critic_state(self) -> np.ndarray:
        """What an asymmetric critic sees beyond the policy's inputs, float32 (5,), in the order of
        :data:`snaketrack.train.privileged_critic.CRITIC_STATE`: the true distance minus d_t (m), the true
        bearing (rad), the target's pace (m/s), the simulator's head speed (m/s) and the episode's missed
        share. The robot measures none of these; the actor never sees them."""
        distance, bearing = self.robot.distance_and_bearing()
        return np.array(
            [distance - self.config.reward.target_distance, bearing, self.pacer.speed(),
             self.robot.head_speed(), self.draw.perception.missed_share],
            dtype=np.float32,
        )  # fmt: skip

    def _info(self, distance: float, bearing: float) -> dict:
        """The info of the current state, given its :meth:`SimRobot.distance_and_bearing` (m, rad)."""
        r = self.robot
        return {
            "head_xy": r.head_xy(),
            "target_xy": r.target_xy(),
            "head_heading": r.head_heading(),
            "distance": distance,
            "bearing_error": bearing,
            "target_visible": self._visible,
            "steps_unseen": self._unseen,
            "time": self._steps * self.dt,
        }

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        if self._viewer is None:
            self._viewer = mujoco.Renderer(self.robot.model, height=480, width=640)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:2] = (self.robot.head_xy() + self.robot.target_xy()) / 2
        cam.distance, cam.elevation, cam.azimuth = 9.0, -60.0, 90.0
        self._viewer.update_scene(self.robot.data, camera=cam)
        return self._viewer.render()

    def close(self):
        for r in (self._camera, self._viewer):
            if r is not None:
                r.close()
        self._camera = self._viewer = None
