"""Make the shipped simulated-camera calibration ``snaketrack/calibrations/default_sim.toml``.

Renders the nominal scene (``SceneSpec()``) from the head camera at 160x100 with the target at the
distances and bearings the tracking task sees, writes the frames as PNG files and runs the calibrate
command on them, exactly as on a real camera's pictures. Run from the repository root::

    .venv/bin/python -m snaketrack.sim.make_default_calibration            # refuses to replace the file
    .venv/bin/python -m snaketrack.sim.make_default_calibration --overwrite
"""

from __future__ import annotations

import os
import sys
import tempfile

import cv2

from snaketrack.calibration import calibrate_cli
from snaketrack.calibration_file import DEFAULT_SIM_PATH
from snaketrack.sim.calibration_frames import render_frames, target_positions
from snaketrack.sim.scene import SceneSpec

DISTANCES_M = (1.5, 2.0, 3.0, 4.0, 5.0, 6.0)
"""Target distances (m): the 2 to 6 m band the pace rule keeps it in, and a closer one."""
BEARINGS_DEG = (-40.0, -20.0, 0.0, 20.0, 40.0)
"""Target bearings (deg) from the camera's axis, within the field of view."""
WIDTH, HEIGHT = 160, 100
OUT = DEFAULT_SIM_PATH
"""Where the file is written: the packaged default that :func:`snaketrack.calibration_file.default_calibration`
reads."""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    frames = render_frames(SceneSpec(), target_positions(DISTANCES_M, BEARINGS_DEG), WIDTH, HEIGHT)
    with tempfile.TemporaryDirectory() as tmp:
        for i, f in enumerate(frames):
            name = f"sim_d{f.distance_m:.1f}_b{f.bearing_deg:+.0f}_{i:02d}.png"
            cv2.imwrite(os.path.join(tmp, name), f.bgr)
        cwd = os.getcwd()
        os.chdir(tmp)  # so the file records the frame names, not a temporary folder
        try:
            return calibrate_cli.main(
                ["sim_*.png", "--out", str(OUT), "--overlay", str(OUT.with_name("default_sim_overlay.png")),
                 "--camera-name", "simulated head camera, nominal SceneSpec(), snaketrack.sim.make_default_calibration",
                 "--camera-device", f"mujoco:head_cam render {WIDTH}x{HEIGHT}", *argv]
            )  # fmt: skip
        finally:
            os.chdir(cwd)


if __name__ == "__main__":
    sys.exit(main())
