"""The simulated world: floor, lights, the red target ball and the snake, compiled into a MuJoCo model.

Lighting is kept simple on purpose (a headlight and one light from straight above, no specular, no
shadows) so that the ray-cast camera (``camera.py``) can shade its pixels the way the renderer does.
The renderer draws spheres as polygons (MuJoCo's default 28 slices x 16 stacks); at that default the
rendered ball gave 3-4% less red in the policy's row than the exact sphere the ray-cast camera sees (row
sum 0.617-0.625 against 0.644 over a tracking run), enough for the policy to drive 0.1 m nearer through
the deploy loop than in training. 128 x 64 halves that gap (0.623-0.633); with the CPU renderer a
128 x 80 frame then takes 7.4 ms instead of 3.9 ms and a 640 x 400 one 18.9 ms instead of 13.8 ms.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from snaketrack.hardware.robot_description import (
    ROBOT_GEOM_GROUP,
    SnakeSpec,
    snake_actuator_xml,
    snake_body_xml,
    snake_sensor_xml,
)
from snaketrack.interface import PAPER_INTERFACE, PolicyInterface

DISTRACTOR_SHAPES = ("box", "cylinder", "sphere")


@dataclass(frozen=True)
class Distractor:
    """A static object in view that is not the target (a box, a cylinder or a ball), with no collisions."""

    name: str
    """Geom name suffix: the geom is ``distractor_<name>``, its material the same."""
    shape: str
    """One of DISTRACTOR_SHAPES."""
    pos: tuple[float, float, float]
    """Centre in the world (m)."""
    size: tuple[float, ...]
    """MuJoCo geom size (m): box half-extents (3), cylinder (radius, half-height), sphere (radius,)."""
    rgb: tuple[float, float, float]
    """Colour, linear RGB in [0, 1]."""

    def __post_init__(self):
        if self.shape not in DISTRACTOR_SHAPES:
            raise ValueError(f"distractor shape must be one of {DISTRACTOR_SHAPES}, got {self.shape!r}")


@dataclass(frozen=True)
class SceneSpec:
    """Colours and lights of the world. Colours are linear RGB in [0, 1]."""

    target_radius: float = 0.2
    """Radius of the red ball (m)."""
    target_rgb: tuple[float, float, float] = (0.85, 0.05, 0.05)
    floor_rgb: tuple[float, float, float] = (0.55, 0.55, 0.55)
    sky_rgb: tuple[float, float, float] = (0.75, 0.75, 0.75)
    robot_rgb: tuple[float, float, float] = (0.2, 0.3, 0.7)
    headlight_ambient: float = 0.4
    headlight_diffuse: float = 0.5
    top_light_diffuse: float = 0.45
    """Diffuse strength of the directional light shining straight down."""
    distractors: tuple[Distractor, ...] = ()
    """Other objects in view (calibration scenes: an orange box, a pink cylinder, skin, wood); none in
    training. With none the MJCF is exactly the scene without the field."""


def lit(scene: SceneSpec, scale: float) -> SceneSpec:
    """`scene` with the headlight's ambient and diffuse and the top light all multiplied by `scale`."""
    return replace(
        scene,
        headlight_ambient=scene.headlight_ambient * scale,
        headlight_diffuse=scene.headlight_diffuse * scale,
        top_light_diffuse=scene.top_light_diffuse * scale,
    )


def jittered(scene: SceneSpec, rng: np.random.Generator, amount: float = 0.05) -> SceneSpec:
    """`scene` with each channel of the target, floor and sky colours shifted by U(-amount, amount),
    clipped to [0, 1] (the training env's colour jitter)."""

    def shift(rgb):
        return tuple(float(np.clip(c + rng.uniform(-amount, amount), 0.0, 1.0)) for c in rgb)

    return replace(
        scene,
        target_rgb=shift(scene.target_rgb),
        floor_rgb=shift(scene.floor_rgb),
        sky_rgb=shift(scene.sky_rgb),
    )


def scene_xml(
    snake: SnakeSpec = SnakeSpec(),
    scene: SceneSpec = SceneSpec(),
    interface: PolicyInterface = PAPER_INTERFACE,
) -> str:
    """The complete MJCF document of the tracking world."""

    def rgb(c):
        return " ".join(f"{v:.4f}" for v in c)

    a, d = scene.headlight_ambient, scene.headlight_diffuse
    # appended to existing lines, so that a scene without distractors gives the same bytes as before
    distractor_materials = "".join(
        f'\n    <material name="distractor_{o.name}" rgba="{rgb(o.rgb)} 1" specular="0" shininess="0" '
        'reflectance="0"/>'
        for o in scene.distractors
    )
    distractor_geoms = "".join(
        f'\n    <geom name="distractor_{o.name}" type="{o.shape}" pos="{rgb(o.pos)}" size="{rgb(o.size)}" '
        f'material="distractor_{o.name}" contype="0" conaffinity="0"/>'
        for o in scene.distractors
    )
    return f"""
<mujoco model="snake_tracking">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{interface.physics_timestep_s}" integrator="implicitfast"/>
  <size memory="2M"/>
  <visual>
    <quality shadowsize="0" offsamples="4" numslices="128" numstacks="64"/>
    <headlight ambient="{a} {a} {a}" diffuse="{d} {d} {d}" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
    <map znear="0.01" zfar="60"/>
    <rgba haze="0 0 0 0"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="flat" rgb1="{rgb(scene.sky_rgb)}" rgb2="{rgb(scene.sky_rgb)}"
      width="8" height="8"/>
    <material name="target" rgba="{rgb(scene.target_rgb)} 1" specular="0" shininess="0" reflectance="0"/>
    <material name="floor" rgba="{rgb(scene.floor_rgb)} 1" specular="0" shininess="0" reflectance="0"/>
    <material name="robot" rgba="{rgb(scene.robot_rgb)} 1" specular="0" shininess="0" reflectance="0"/>{distractor_materials}
  </asset>
  <default>
    <default class="robot">
      <geom group="{ROBOT_GEOM_GROUP}" material="robot"/>
    </default>
  </default>
  <worldbody>
    <light name="top" directional="true" castshadow="false" pos="0 0 10" dir="0 0 -1"
      diffuse="{scene.top_light_diffuse} {scene.top_light_diffuse} {scene.top_light_diffuse}"
      specular="0 0 0" ambient="0 0 0"/>
    <geom name="floor" type="plane" size="0 0 1" material="floor" friction="1 0.005 0.0001"/>
    <body name="target" mocap="true" pos="4 0 {scene.target_radius}">
      <geom name="target" type="sphere" size="{scene.target_radius}" material="target"
        contype="0" conaffinity="0"/>
    </body>{distractor_geoms}
    {snake_body_xml(snake, interface)}
  </worldbody>
  <actuator>{snake_actuator_xml(snake)}</actuator>
  <sensor>{snake_sensor_xml()}</sensor>
</mujoco>
"""


def build_model(
    snake: SnakeSpec = SnakeSpec(),
    scene: SceneSpec = SceneSpec(),
    interface: PolicyInterface = PAPER_INTERFACE,
) -> mujoco.MjModel:
    """Compile the tracking world. Raises ValueError if the physics timestep does not divide the period."""
    interface.physics_substeps  # noqa: B018 - validates the control period against the timestep
    return mujoco.MjModel.from_xml_string(scene_xml(snake, scene, interface))
