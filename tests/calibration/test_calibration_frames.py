"""The rendered calibration scenes: distractors leave the default world unchanged, the set covers the lights,
floors, skies and distractors it claims, and the committed data is what the generator renders."""

from __future__ import annotations

import cv2
import numpy as np
from calibration_scenes import DATA, committed_set

from snaketrack.sim.calibration_frames import (
    DISTRACTOR_KINDS,
    FLOORS,
    LIGHT_SCALES,
    SKIES,
    calibration_shots,
    render_shots,
)
from snaketrack.sim.scene import Distractor, SceneSpec, lit, scene_xml


def test_distractors_only_add_their_lines_to_the_world():
    plain = scene_xml()
    assert scene_xml(scene=SceneSpec(distractors=())) == plain
    box = Distractor("box", "box", (3.0, 1.0, 0.3), (0.3, 0.3, 0.3), (1.0, 0.35, 0.05))
    with_box = scene_xml(scene=SceneSpec(distractors=(box,)))
    lines = with_box.splitlines(keepends=True)
    added = [line for line in lines if "distractor_box" in line]
    assert len(added) == 2  # its material and its geom
    assert "".join(line for line in lines if line not in added) == plain
    assert 'type="box" pos="3.0000 1.0000 0.3000" size="0.3000 0.3000 0.3000"' in added[1]


def test_lit_scales_every_light():
    s = lit(SceneSpec(), 0.5)
    assert (s.headlight_ambient, s.headlight_diffuse, s.top_light_diffuse) == (0.2, 0.25, 0.225)


def test_the_set_covers_lights_floors_skies_and_distractors():
    shots = calibration_shots()
    assert len(shots) == 36 and [s.name for s in shots] == [s.name[:-4] for s in committed_set()]
    scenes = [s.scene for s in shots]
    assert {sc.floor_rgb for sc in scenes} == set(FLOORS.values())
    assert {sc.sky_rgb for sc in scenes} == set(SKIES.values())
    scales = {round(sc.headlight_ambient / SceneSpec().headlight_ambient, 6) for sc in scenes}
    assert scales == set(LIGHT_SCALES)
    kinds = {d.name.rsplit("_", 1)[0] for sc in scenes for d in sc.distractors}
    assert kinds == set(DISTRACTOR_KINDS)
    distances = [float(np.hypot(*s.target_pos[:2])) for s in shots]
    assert 1.5 <= min(distances) < 2.0 and 5.0 < max(distances) <= 6.0
    assert calibration_shots() == shots  # deterministic


def test_committed_data_is_what_the_generator_renders():
    shots = calibration_shots()[:3]
    for shot, frame in zip(shots, render_shots(shots), strict=True):
        mask = cv2.imread(str(DATA / f"{shot.name}_mask.png"), cv2.IMREAD_GRAYSCALE) > 127
        committed = cv2.imread(str(DATA / f"{shot.name}.png"), cv2.IMREAD_COLOR)
        assert (mask != frame.target_mask).sum() <= 2
        assert np.abs(committed.astype(int) - frame.bgr).mean() < 1.0


def test_committed_set_is_small():
    assert sum(p.stat().st_size for p in DATA.glob("*.png")) < 1_000_000  # measured 0.3 MB
