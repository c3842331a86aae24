"""Rendered head-camera frames of the simulated scene with the truth about the target (needs MuJoCo).

- :func:`render_frames`: one scene, the target at several positions, each frame with its true target mask
  (segmentation render);
- :func:`lit`, :func:`jittered`: a scene with every light scaled, or its target, floor and sky colours
  shifted per channel (what the training env randomizes);
- :func:`calibration_shots`, :func:`write_calibration_set`: the varied scenes (lights 0.3x-2x, grey,
  brown, green and beige floors, grey, blue, warm and pink skies, orange, pink, skin-coloured and wooden
  distractors) whose frames and masks are the calibration tests' data (``tests/calibration/data/``).

Used to make the shipped simulated-camera calibration (:mod:`snaketrack.sim.make_default_calibration`)
and by the calibration tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import mujoco
import numpy as np

from snaketrack.hardware.robot_description import SnakeSpec
from snaketrack.interface import PAPER_INTERFACE, CameraGrid
from snaketrack.sim.cameras import HEAD_CAMERA, RenderedCamera, head_camera_geomgroup
from snaketrack.sim.scene import Distractor, SceneSpec, build_model, jittered, lit


@dataclass(frozen=True)
class SimFrame:
    """One rendered frame and where the target truly is in it."""

    bgr: np.ndarray
    """The head camera's image, shape (H, W, 3) uint8 BGR."""
    target_mask: np.ndarray
    """Pixels whose centre sees the target (segmentation render), shape (H, W) bool."""
    column: float
    """Column of the target centre's projection on the policy's grid, in [0, grid.width), pixel centres
    at +0.5; NaN when the target is behind the camera."""
    distance_m: float
    bearing_deg: float
    """Bearing of the target from the camera's forward axis (positive to the left, as +y is)."""


def target_positions(distances_m: Sequence[float], bearings_deg: Sequence[float], height_m: float = 0.2):
    """World positions (x, y, z) of the target at each distance and bearing from the origin along +x."""
    return [
        (d * math.cos(math.radians(b)), d * math.sin(math.radians(b)), height_m)
        for d in distances_m
        for b in bearings_deg
    ]


def render_frames(
    scene: SceneSpec,
    positions: Sequence[tuple[float, float, float]],
    width: int = 160,
    height: int = 100,
    grid: CameraGrid = PAPER_INTERFACE.camera,
) -> list[SimFrame]:
    """Render the head camera with the target (mocap body "target") at each world position (m)."""
    model = build_model(snake=SnakeSpec(), scene=scene)
    data = mujoco.MjData(model)
    camera = RenderedCamera(model, width, height)
    seg = mujoco.Renderer(model, height=height, width=width)
    seg.enable_segmentation_rendering()
    option = mujoco.MjvOption()
    option.geomgroup[:] = head_camera_geomgroup()
    target_geom = model.geom("target").id
    mocap = model.body("target").mocapid[0]
    cam_id = model.camera(HEAD_CAMERA).id
    tan_half_x = math.tan(math.radians(model.cam_fovy[cam_id]) / 2) * width / height
    out = []
    try:
        for pos in positions:
            data.mocap_pos[mocap] = pos
            mujoco.mj_forward(model, data)
            bgr = camera.frame(data)
            seg.update_scene(data, camera=HEAD_CAMERA, scene_option=option)
            ids = seg.render()
            mask = (ids[..., 0] == target_geom) & (ids[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
            cam_pos, rot = data.cam_xpos[cam_id], data.cam_xmat[cam_id].reshape(3, 3)
            p = rot.T @ (np.asarray(pos) - cam_pos)  # camera frame: x right, y up, looking along -z
            column = (p[0] / -p[2] / tan_half_x + 1) / 2 * grid.width if p[2] < 0 else math.nan
            forward, rel = -rot[:, 2], np.asarray(pos) - cam_pos
            bearing = math.degrees(math.atan2(rel[1], rel[0]) - math.atan2(forward[1], forward[0]))
            out.append(SimFrame(bgr, mask, float(column), float(np.hypot(rel[0], rel[1])), bearing))
    finally:
        camera.close()
        seg.close()
    return out


FLOORS: dict[str, tuple[float, float, float]] = {
    "grey": (0.55, 0.55, 0.55),
    "brown": (0.42, 0.26, 0.16),  # a wooden floor: hue about 23 deg, saturation 0.6
    "green": (0.30, 0.50, 0.30),
    "beige": (0.80, 0.72, 0.58),
}
"""Floor colours of the calibration set (linear RGB)."""
SKIES: dict[str, tuple[float, float, float]] = {
    "grey": (0.75, 0.75, 0.75),
    "blue": (0.45, 0.60, 0.90),
    "warm": (0.95, 0.78, 0.55),
    "pink": (0.95, 0.70, 0.75),  # the hue of red, at saturation 0.26
}
"""Sky (background wall) colours of the calibration set (linear RGB)."""
DISTRACTOR_KINDS: dict[str, tuple[str, tuple[float, ...], tuple[float, float, float]]] = {
    "orange_box": ("box", (0.3, 0.3, 0.3), (1.0, 0.35, 0.05)),  # hue 19 deg, saturation 0.95
    "pink_cylinder": ("cylinder", (0.2, 0.5), (0.95, 0.42, 0.62)),  # hue 337 deg, saturation 0.56
    "skin_cylinder": ("cylinder", (0.1, 0.5), (0.88, 0.62, 0.48)),  # a leg: hue 21 deg, saturation 0.45
    "skin_ball": ("sphere", (0.18,), (0.80, 0.55, 0.45)),  # a head
    "wood_box": ("box", (0.6, 0.15, 0.25), (0.55, 0.36, 0.18)),  # a crate: hue 29 deg, saturation 0.67
}
"""Things in view that are not the target: (MuJoCo shape, size in m, linear RGB)."""
LIGHT_SCALES = (0.3, 0.5, 0.75, 1.0, 1.5, 2.0)
"""Factors on every light of the nominal scene in the calibration set."""


@dataclass(frozen=True)
class CalibrationShot:
    """One frame of a calibration set: the scene and where the target is."""

    name: str
    """File stem, e.g. "s07_brown_pink_l0.3_d4.5_b-20"."""
    scene: SceneSpec
    target_pos: tuple[float, float, float]
    """World position of the target's centre (m); the camera looks along +x from near the origin."""


def _distractor(kind: str, index: int, distance_m: float, bearing_deg: float) -> Distractor:
    shape, size, rgb = DISTRACTOR_KINDS[kind]
    lift = size[2] if shape == "box" else size[-1]  # stand it on the floor
    b = math.radians(bearing_deg)
    return Distractor(
        f"{kind}_{index}", shape, (distance_m * math.cos(b), distance_m * math.sin(b), lift), size, rgb
    )


def calibration_shots(count: int = 36, seed: int = 14) -> list[CalibrationShot]:
    """The varied calibration set: `count` shots drawn from a generator seeded with `seed` (deterministic).

    Each shot cycles through the floors and skies (every pairing appears within 16 shots) and the light
    scales, has the target's colour jittered by +-0.05 per channel, the target at 1.5-6 m (log-uniform,
    so that near, large views are common too) and -40 to +40 deg, and one to three distractors at
    1.5-6 m placed beside it in bearing (so that they never hide it) and beside each other; every kind
    of distractor appears in the set.
    """
    rng = np.random.default_rng(seed)
    floors, skies, kinds = list(FLOORS), list(SKIES), list(DISTRACTOR_KINDS)
    shots = []
    for i in range(count):
        floor, sky = floors[i % 4], skies[(i // 4 + i) % 4]
        light = LIGHT_SCALES[i % len(LIGHT_SCALES)]
        distance = float(np.exp(rng.uniform(np.log(1.5), np.log(6.0))))  # log-uniform: near ones too
        bearing = float(rng.uniform(-40.0, 40.0))
        chosen = [kinds[i % len(kinds)]] + list(
            rng.choice(kinds, size=int(rng.integers(0, 3)), replace=False)
        )
        target_half_deg = math.degrees(math.atan(0.2 / distance))
        distractors = []  # (kind, bearing deg, distance m, index, half width deg)
        for j, kind in enumerate(dict.fromkeys(chosen)):
            d = float(rng.uniform(1.5, 6.0))
            for attempt in range(10_000):
                if attempt and attempt % 200 == 0:  # no room at this distance: move it farther back
                    d += 0.5
                half = math.degrees(math.atan(max(DISTRACTOR_KINDS[kind][1][:2]) * 1.5 / d))
                b = float(rng.uniform(-45.0, 45.0))
                if abs(b - bearing) >= half + target_half_deg + 3 and all(
                    abs(b - o[1]) >= half + o[4] + 2 for o in distractors
                ):
                    break
            distractors.append((kind, b, d, j, half))
        scene = replace(
            lit(SceneSpec(), light),
            floor_rgb=FLOORS[floor],
            sky_rgb=SKIES[sky],
            distractors=tuple(_distractor(k, j, d, b) for k, b, d, j, _ in distractors),
        )
        scene = replace(scene, target_rgb=jittered(scene, rng).target_rgb)
        (pos,) = target_positions([distance], [bearing])
        shots.append(
            CalibrationShot(f"s{i:02d}_{floor}_{sky}_l{light:g}_d{distance:.1f}_b{bearing:+.0f}", scene, pos)
        )
    return shots


def render_shots(shots: Sequence[CalibrationShot], width: int = 160, height: int = 100) -> list[SimFrame]:
    """Render each shot's frame with its true target mask (one model per shot: their scenes differ)."""
    return [render_frames(s.scene, [s.target_pos], width, height)[0] for s in shots]


def write_calibration_set(
    folder: str | Path, count: int = 36, seed: int = 14, width: int = 160, height: int = 100
) -> list[Path]:
    """Render :func:`calibration_shots` and write ``<name>.png`` (BGR frame) and ``<name>_mask.png``
    (true target mask, 255 where a pixel's centre sees the target) into `folder`. Returns the frame paths.

    Regenerate the committed test data with::

        .venv/bin/python -c "from snaketrack.sim.calibration_frames import write_calibration_set as w; w('tests/calibration/data')"
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shots = calibration_shots(count, seed)
    paths = []
    for shot, frame in zip(shots, render_shots(shots, width, height), strict=True):
        path = folder / f"{shot.name}.png"
        cv2.imwrite(str(path), frame.bgr, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        cv2.imwrite(str(folder / f"{shot.name}_mask.png"), frame.target_mask.astype(np.uint8) * 255,
                    [cv2.IMWRITE_PNG_COMPRESSION, 9])  # fmt: skip
        paths.append(path)
    return paths
