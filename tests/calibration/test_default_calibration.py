"""The shipped simulated-camera classifier holds across what the training env randomizes: lights 0.3x-2x
and the target, floor and sky colours jittered by +-0.05 per channel, on frames it was not made from."""

from __future__ import annotations

import numpy as np
from calibration_scenes import grow, shrink

from snaketrack.calibration_file import default_colour_model
from snaketrack.colour_model import target_mask
from snaketrack.sim.calibration_frames import render_frames, target_positions
from snaketrack.sim.scene import SceneSpec, jittered, lit


def test_shipped_classifier_holds_across_lights_and_colour_jitter():
    model = default_colour_model()
    rng = np.random.default_rng(2026)  # not the seed the shipped file was made with
    found = inner = taken = background = 0
    worst = 1.0
    for light in (0.3, 0.4, 1.0, 1.7, 2.0):
        scene = jittered(lit(SceneSpec(), light), rng, 0.05)
        for f in render_frames(scene, target_positions((1.8, 3.5), (-35.0, 10.0)), 160, 100):
            m = target_mask(f.bgr, model).astype(bool)
            core, clear = shrink(f.target_mask, 1), ~grow(f.target_mask, 2)
            found, inner = found + int(m[core].sum()), inner + int(core.sum())
            taken, background = taken + int(m[clear].sum()), background + int(clear.sum())
            worst = min(worst, float(m[core].mean()))
    # measured: every inner pixel found (worst frame 100%), no background pixel taken
    assert found / inner >= 0.95 and taken / background <= 0.001 and worst >= 0.95
    assert found == inner and taken == 0
