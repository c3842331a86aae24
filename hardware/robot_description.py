"""The snake robot's description: dimensions, masses, joints and actuators, and its MJCF body.

Nine identical modules in a chain, head first along +x, joined by eight yaw joints *between* the modules;
each module rides on two passive wheels at its centre, which roll freely along the module and resist
sliding sideways (the anisotropic friction that lets a snake push itself forward). Sizes follow the
authors' model (docs/reference.md section 6): modules 0.35 m apart, a 0.25 x 0.10 x 0.10 m body.

Why the joints sit between the modules: with the joints at the module centres, on the wheel axles, the
chain has a long head link and no tail link, and a prototype of that layout moved backwards for some
forward gaits (docs/reference.md section 10). The locomotion tests in ``tests/sim/test_locomotion.py`` pin
the behaviour that this layout gives.

Wheel shape: spheres, one contact point each. docs/reference.md (section 6) reports cylinders at about twice the solver
cost; ``bench/bench_env.py`` measures both side by side, and with MuJoCo 4.0 on this project's machines the
cylinder model stepped *faster* (about 0.6x the sphere model's time per step). The locomotion tests, the
training and the shipped policy use spheres; moving to cylinders means re-running the locomotion tests
and retraining, so it is left as a measured option (``SnakeSpec(wheel_shape="cylinder")``).

This module writes MJCF text only and does not need MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from snaketrack.interface import PAPER_INTERFACE, PolicyInterface


@dataclass(frozen=True)
class SnakeSpec:
    """Physical parameters of the snake. Lengths in m, masses in kg, angles in rad."""

    num_modules: int = 9
    module_spacing: float = 0.35
    """Distance between neighbouring module centres (m); joints sit halfway between."""
    body_half_size: tuple[float, float, float] = (0.125, 0.05, 0.05)
    """Half-sizes of a module's box (m): length, width, height."""
    module_mass: float = 2.0
    """Mass of one module's body without its wheels (kg)."""
    wheel_radius: float = 0.05
    wheel_mass: float = 0.1
    wheel_track: float = 0.07
    """Lateral offset of each wheel from the module's centreline (m)."""
    wheel_shape: str = "sphere"
    """"sphere" (one contact point, fast) or "cylinder" (the authors' shape, about 2x the solver cost)."""
    wheel_friction: float = 1.0
    """Sliding friction coefficient of the wheels on the floor."""
    wheel_damping: float = 0.0005
    """Wheel hinge damping (N m s/rad). Must stay tiny: 0.05 already stalls the snake."""
    joint_limit: float = math.pi / 2
    joint_damping: float = 0.5
    """Yaw joint damping (N m s/rad)."""
    joint_armature: float = 0.01
    actuator_kp: float = 20.0
    """Position servo stiffness (N m/rad), as in the authors' model."""
    actuator_force_limit: float = 20.0
    """Servo torque limit (N m)."""
    camera_height: float = 0.1
    """Height of the head camera above the floor (m): the top of the head module."""
    camera_pitch_deg: float | None = None
    """Downward pitch of the head camera (deg). None: pitch so that the sampled row looks level, which
    keeps the 0.2 m ball in that row at every distance (a level camera's row 10 looks 2.9 deg up and
    misses the ball beyond about 6 m)."""

    @property
    def num_joints(self) -> int:
        return self.num_modules - 1

    @property
    def ride_height(self) -> float:
        """Height of the module centres above the floor (m): the wheels' axle height."""
        return self.wheel_radius

    def resolved_camera_pitch_deg(self, interface: PolicyInterface = PAPER_INTERFACE) -> float:
        if self.camera_pitch_deg is not None:
            return self.camera_pitch_deg
        return interface.camera.row_elevation_deg


def joint_names(spec: SnakeSpec = SnakeSpec()) -> list[str]:
    """Yaw joint names, head to tail: j1..j8."""
    return [f"j{i + 1}" for i in range(spec.num_joints)]


def module_names(spec: SnakeSpec = SnakeSpec()) -> list[str]:
    """Module body names, head to tail: m0 (head) .. m8."""
    return [f"m{i}" for i in range(spec.num_modules)]


ROBOT_GEOM_GROUP = 2
"""Geom group of the robot's own geoms; the head camera does not see this group."""


def _wheel_geoms(spec: SnakeSpec, i: int) -> str:
    r = spec.wheel_radius
    out = []
    for side, y in (("l", spec.wheel_track), ("r", -spec.wheel_track)):
        if spec.wheel_shape == "sphere":
            geom = f'<geom name="w{i}{side}" type="sphere" size="{r}" mass="{spec.wheel_mass}"'
        elif spec.wheel_shape == "cylinder":
            geom = f'<geom name="w{i}{side}" type="cylinder" size="{r} 0.01" euler="90 0 0" mass="{spec.wheel_mass}"'
        else:
            raise ValueError(f"wheel_shape must be 'sphere' or 'cylinder', got {spec.wheel_shape!r}")
        out.append(
            f'<body name="wheel{i}{side}" pos="0 {y} 0">'
            f'<joint name="wj{i}{side}" type="hinge" axis="0 1 0" damping="{spec.wheel_damping}" armature="0.0005"/>'
            f'{geom} friction="{spec.wheel_friction} 0.005 0.0001" class="robot" contype="1" conaffinity="0"/>'
            f"</body>"
        )
    return "".join(out)


def snake_body_xml(spec: SnakeSpec = SnakeSpec(), interface: PolicyInterface = PAPER_INTERFACE) -> str:
    """MJCF of the snake's body tree (a <body> element to place in <worldbody>), head at the origin."""
    hx, hy, hz = spec.body_half_size
    pitch = math.radians(spec.resolved_camera_pitch_deg(interface))
    cam_z = spec.camera_height - spec.ride_height
    xyaxes = f"0 -1 0 {math.sin(pitch):.6f} 0 {math.cos(pitch):.6f}"

    def module(i: int) -> str:
        return (
            f'<geom name="body{i}" type="box" size="{hx} {hy} {hz}" mass="{spec.module_mass}" class="robot" '
            f'contype="0" conaffinity="0"/>' + _wheel_geoms(spec, i)
        )

    head = (
        f'<body name="m0" pos="0 0 {spec.ride_height}">'
        f'<freejoint name="root"/>'
        f'<site name="head" pos="0 0 0" size="0.01"/>'
        f'<camera name="head_cam" pos="0 0 {cam_z}" xyaxes="{xyaxes}" fovy="{interface.camera.fovy_deg}"/>'
        + module(0)
    )
    tail = ""
    for i in range(1, spec.num_modules):
        tail += (
            f'<body name="m{i}" pos="{-spec.module_spacing} 0 0">'
            f'<joint name="j{i}" type="hinge" axis="0 0 1" pos="{spec.module_spacing / 2} 0 0" '
            f'range="{-spec.joint_limit} {spec.joint_limit}" limited="true" damping="{spec.joint_damping}" '
            f'armature="{spec.joint_armature}"/>' + module(i)
        )
    tail += "</body>" * (spec.num_modules - 1)
    return head + tail + "</body>"


def snake_actuator_xml(spec: SnakeSpec = SnakeSpec()) -> str:
    """MJCF <actuator> children: one position servo per yaw joint, named like its joint."""
    lim = spec.joint_limit
    f = spec.actuator_force_limit
    return "".join(
        f'<position name="{j}" joint="{j}" kp="{spec.actuator_kp}" ctrlrange="{-lim} {lim}" ctrllimited="true" '
        f'forcerange="{-f} {f}" forcelimited="true"/>'
        for j in joint_names(spec)
    )


def snake_sensor_xml() -> str:
    """MJCF <sensor> children: the head's linear velocity (in the head frame) and orientation."""
    return '<velocimeter name="head_vel" site="head"/><framequat name="head_quat" objtype="site" objname="head"/>'
