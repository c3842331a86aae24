"""Make the shipped simulated-camera calibration ``snaketrack/calibrations/default_sim.toml``.

Renders the nominal scene (``SceneSpec()``) from the head camera at 160x100 as the training env sees it:
every light scaled by 0.3x to 2x (the env's brightness range) and the target, floor and sky colours
jittered by +-0.05 per channel (its colour jitter), two jitter draws per light scale, with the target at
the distances and bearings the tracking task sees. Writes the frames as PNG files and runs the calibrate
command on them, exactly as on a real camera's pictures, so that the shipped classifier holds across
what training randomizes. Run from the repository root::

    .venv/bin/python -m snaketrack.sim.make_default_calibration            # refuses to replace the file
    .venv/bin/python -m snaketrack.sim.make_default_calibration --overwrite
"""

from __future__ import annotations

import os
import sys
import tempfile

import cv2
import numpy as np

from snaketrack.calibration import calibrate_cli
from snaketrack.calibration_file import DEFAULT_SIM_PATH
from snaketrack.sim.calibration_frames import SimFrame, render_frames, target_positions
from snaketrack.sim.scene import SceneSpec, jittered, lit

LIGHT_SCALES = (0.3, 0.5, 0.75, 1.0, 1.5, 2.0)
"""Factors on every light: the training env's brightness range, 0.3x to 2x."""
COLOUR_JITTER = 0.05
"""Per-channel shift of the target, floor and sky colours (the training env's)."""
DRAWS_PER_LIGHT = 2
"""Jitter draws per light scale."""
SEED = 14
DISTANCES_M = (1.5, 2.0, 3.0, 4.0, 5.0, 6.0)
"""Target distances (m): the 2 to 6 m band the pace rule keeps it in, and a closer one."""
BEARINGS_DEG = (-40.0, -20.0, 0.0, 20.0, 40.0, -30.0)
"""Target bearings (deg) from the camera's axis, within the field of view; paired with the distances."""
WIDTH, HEIGHT = 160, 100
OUT = DEFAULT_SIM_PATH
"""Where the file is written: the packaged default that :func:`snaketrack.calibration_file.default_calibration`
reads."""


def default_calibration_frames() -> list[tuple[str, SimFrame]]:
    """(file name, rendered frame) of every frame the shipped calibration is made from (deterministic)."""
    rng = np.random.default_rng(SEED)
    out = []
    for light in LIGHT_SCALES:
        for draw in range(DRAWS_PER_LIGHT):
            scene = jittered(lit(SceneSpec(), light), rng, COLOUR_JITTER)
            shift = draw * 3  # the second draw pairs distances with other bearings
            positions = [
                target_positions([d], [BEARINGS_DEG[(k + shift) % len(BEARINGS_DEG)]])[0]
                for k, d in enumerate(DISTANCES_M)
            ]
            for f in render_frames(scene, positions, WIDTH, HEIGHT):
                name = f"sim_l{light:g}_j{draw}_d{f.distance_m:.1f}_b{f.bearing_deg:+.0f}_{len(out):02d}.png"
                out.append((name, f))
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    frames = default_calibration_frames()
    with tempfile.TemporaryDirectory() as tmp:
        for name, f in frames:
            cv2.imwrite(os.path.join(tmp, name), f.bgr)
        cwd = os.getcwd()
        os.chdir(tmp)  # so the file records the frame names, not a temporary folder
        try:
            return calibrate_cli.main(
                ["sim_*.png", "--out", str(OUT), "--overlay", str(OUT.with_name("default_sim_overlay.png")),
                 "--camera-name", "simulated head camera, SceneSpec() with lights 0.3x-2x and colour jitter "
                 "+-0.05, snaketrack.sim.make_default_calibration",
                 "--camera-device", f"mujoco:head_cam render {WIDTH}x{HEIGHT}", *argv]
            )  # fmt: skip
        finally:
            os.chdir(cwd)


if __name__ == "__main__":
    sys.exit(main())
