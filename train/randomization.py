"""Domain randomization: what is drawn per episode, and how a draw is applied to the simulation.

A :class:`DomainRandomization` config holds the ranges; :func:`sample` draws one :class:`Draw` from a
seeded generator; :func:`apply_physics` writes its physics part into a MuJoCo model from the nominal
values. The env records every draw in ``info["randomization"]`` at reset. Evaluation uses ``None`` (off).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from snaketrack.hardware.robot_description import SnakeSpec, joint_names, module_names
from snaketrack.sim.scene import SceneSpec, jittered, lit
from snaketrack.sim.tracks import SpeedProfile, draw_speed_profile
from snaketrack.task import TASK
from snaketrack.train.perception_noise import PerceptionDraw, PerceptionRandomization, sample_perception


@dataclass(frozen=True)
class DomainRandomization:
    """Ranges of the per-episode draws. (lo, hi) pairs are uniform; a std is Gaussian noise per step."""

    wheel_friction: tuple[float, float] = (0.6, 1.2)
    """Sliding friction coefficient of the wheels."""
    module_mass_scale: tuple[float, float] = (0.8, 1.2)
    """Factor on every module's mass and inertia (one factor per episode)."""
    actuator_gain_scale: tuple[float, float] = (0.8, 1.2)
    """Factor on the position servos' stiffness kp."""
    force_limit_scale: tuple[float, float] = (0.8, 1.1)
    """Factor on the servos' torque limit."""
    joint_damping_scale: tuple[float, float] = (0.5, 2.0)
    latency_steps: tuple[int, int] = (0, 2)
    """Control latency in whole control periods, inclusive range."""
    joint_pos_noise: float = 0.01
    """Std of the joint angle noise (rad)."""
    joint_vel_noise: float = 0.05
    """Std of the joint velocity noise (rad/s)."""
    head_speed_noise: float = 0.02
    """Std of the head speed noise (m/s)."""
    brightness_scale: tuple[float, float] = (0.3, 2.0)
    """Factor on all light strengths (the rendered camera's; the ray-cast coverage row does not see light)."""
    colour_jitter: float = 0.05
    """Each colour channel of the target, floor and sky is shifted by U(-jitter, jitter)."""
    target_speed: tuple[float, float] = (0.25, 0.35)
    """Target speed along the track (m/s): one per episode, or one per segment with ``pace_segment_s``."""
    pace_segment_s: tuple[float, float] | None = None
    """The target changes pace every U(lo, hi) s within an episode (None: one speed per episode)."""
    stop_share: float = 0.0
    """With ``pace_segment_s``: the share of segments in which the target stands still."""
    perception: PerceptionRandomization = field(default_factory=PerceptionRandomization)
    """What a real camera and classifier do to the row (:mod:`snaketrack.train.perception_noise`)."""


@dataclass(frozen=True)
class Draw:
    """One episode's randomized values (or the nominal ones when randomization is off)."""

    wheel_friction: float
    module_mass_scale: float = 1.0
    actuator_gain_scale: float = 1.0
    force_limit_scale: float = 1.0
    joint_damping_scale: float = 1.0
    latency_steps: int = 0
    joint_pos_noise: float = 0.0
    joint_vel_noise: float = 0.0
    head_speed_noise: float = 0.0
    scene: SceneSpec = SceneSpec()
    target_speed: float = TASK.target_speed_m_s
    speed_profile: SpeedProfile | None = None
    """The target's pace over the episode when it changes (None: ``target_speed`` throughout)."""
    perception: PerceptionDraw = PerceptionDraw()

    def to_dict(self) -> dict:
        return asdict(self)


def nominal_draw(snake: SnakeSpec, scene: SceneSpec, target_speed: float) -> Draw:
    return Draw(wheel_friction=snake.wheel_friction, scene=scene, target_speed=target_speed)


def sample(
    cfg: DomainRandomization,
    rng: np.random.Generator,
    snake: SnakeSpec,
    scene: SceneSpec,
    episode_s: float = 3600.0,
) -> Draw:
    """Draw one episode's values; `episode_s` (s) is how long a changing pace must be drawn for."""

    def u(lo_hi):
        return float(rng.uniform(*lo_hi))

    b = u(cfg.brightness_scale)
    drawn_scene = lit(jittered(scene, rng, cfg.colour_jitter), b)
    return Draw(
        wheel_friction=u(cfg.wheel_friction),
        module_mass_scale=u(cfg.module_mass_scale),
        actuator_gain_scale=u(cfg.actuator_gain_scale),
        force_limit_scale=u(cfg.force_limit_scale),
        joint_damping_scale=u(cfg.joint_damping_scale),
        latency_steps=int(rng.integers(cfg.latency_steps[0], cfg.latency_steps[1], endpoint=True)),
        joint_pos_noise=cfg.joint_pos_noise,
        joint_vel_noise=cfg.joint_vel_noise,
        head_speed_noise=cfg.head_speed_noise,
        scene=drawn_scene,
        target_speed=u(cfg.target_speed),
        speed_profile=None
        if cfg.pace_segment_s is None
        else draw_speed_profile(rng, cfg.target_speed, cfg.pace_segment_s, cfg.stop_share, episode_s),
        perception=sample_perception(cfg.perception, rng),
    )


class PhysicsRandomizer:
    """Writes draws into a model, always starting from the nominal values it saw first."""

    def __init__(self, model: mujoco.MjModel, snake: SnakeSpec):
        m = model
        self.model = model
        self._wheel_geoms = np.array(
            [m.geom(f"w{i}{s}").id for i in range(snake.num_modules) for s in ("l", "r")]
        )
        self._modules = np.array([m.body(b).id for b in module_names(snake)])
        self._acts = np.array([m.actuator(j).id for j in joint_names(snake)])
        self._dofs = np.array([m.joint(j).dofadr[0] for j in joint_names(snake)])
        self._mats = {name: m.material(name).id for name in ("target", "floor")}
        self._top_light = m.light("top").id
        self._nominal = {
            "mass": m.body_mass[self._modules].copy(),
            "inertia": m.body_inertia[self._modules].copy(),
            "gain": m.actuator_gainprm[self._acts, 0].copy(),
            "forcerange": m.actuator_forcerange[self._acts].copy(),
            "damping": m.dof_damping[self._dofs].copy(),
        }

    def apply(self, draw: Draw) -> None:
        m, n = self.model, self._nominal
        m.geom_friction[self._wheel_geoms, 0] = draw.wheel_friction
        m.body_mass[self._modules] = n["mass"] * draw.module_mass_scale
        m.body_inertia[self._modules] = n["inertia"] * draw.module_mass_scale
        kp = n["gain"] * draw.actuator_gain_scale
        m.actuator_gainprm[self._acts, 0] = kp
        m.actuator_biasprm[self._acts, 1] = -kp
        m.actuator_forcerange[self._acts] = n["forcerange"] * draw.force_limit_scale
        m.dof_damping[self._dofs] = n["damping"] * draw.joint_damping_scale
        s = draw.scene
        m.mat_rgba[self._mats["target"], :3] = s.target_rgb
        m.mat_rgba[self._mats["floor"], :3] = s.floor_rgb
        m.vis.headlight.ambient[:] = s.headlight_ambient
        m.vis.headlight.diffuse[:] = s.headlight_diffuse
        m.light_diffuse[self._top_light] = s.top_light_diffuse
