"""Make the shipped simulated-camera calibration ``snaketrack/calibrations/default_sim.toml``.

Renders the nominal scene (``SceneSpec()``) from the head camera at 160x100 as the training env sees it:
every light scaled by 0.3x to 2x (the env's brightness range) and the target, floor and sky colours
jittered by +-0.05 per channel (its colour jitter), two jitter draws per light scale, with the target at
the distances and bearings the tracking task sees. Writes the frames as PNG files and runs the calibrate
command on them, exactly as on a real camera's pictures, so that the shipped classifier holds across
what training randomizes.

Then one step only the simulator can take, since it knows the exact coverage: among the saturation bounds
that still meet the bar on those frames, it keeps the one whose rendered coverage (320 x 200 render ->
classifier -> coverage, lights 0.3x, 1x and 2x, the ball 3.5-4.5 m ahead) is closest to the ray-cast row's
exact coverage. The saturation bound decides how much of an edge pixel the ball must cover before it
counts; the calibrate search puts it midway between ball and background, where the rendered coverage came
out 5% short at nominal light and 9% short at 0.3x, and a policy trained on the exact row halted that
much nearer behind the rendered camera. Run from the repository root::

    .venv/bin/python -m snaketrack.sim.make_default_calibration            # refuses to replace the file
    .venv/bin/python -m snaketrack.sim.make_default_calibration --overwrite
"""

from __future__ import annotations

import os
import sys
import tempfile
from dataclasses import replace

import cv2
import numpy as np

from snaketrack.calibration import calibrate_cli
from snaketrack.calibration.fit import FitSettings, fit_colour_model, score_model
from snaketrack.calibration_file import DEFAULT_SIM_PATH, load_calibration, save_calibration
from snaketrack.colour_model import ColourModel, extract_target_row, hsv_of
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
            code = calibrate_cli.main(
                ["sim_*.png", "--out", str(OUT), "--overlay", str(OUT.with_name("default_sim_overlay.png")),
                 "--camera-name", "simulated head camera, SceneSpec() with lights 0.3x-2x and colour jitter "
                 "+-0.05, snaketrack.sim.make_default_calibration",
                 "--camera-device", f"mujoco:head_cam render {WIDTH}x{HEIGHT}", *argv]
            )  # fmt: skip
        finally:
            os.chdir(cwd)
    if code != 0:
        return code
    cal = load_calibration(OUT)
    model, separation, scan = unbiased_saturation(cal.colour_model, [f.bgr for _, f in frames])
    for row in scan:
        print(f"min_saturation {row['min_saturation']:3d}: rendered / exact coverage {row['coverage_ratio']:.3f}"
              f" ({', '.join(f'{r:.3f}' for r in row['per_light'])} at lights {COVERAGE_LIGHTS})")  # fmt: skip
    print(f"kept min_saturation {model.min_saturation} (the search chose {cal.colour_model.min_saturation})")
    made = replace(cal.made, by=f"{cal.made.by}; min_saturation {cal.colour_model.min_saturation} -> "
                   f"{model.min_saturation} by snaketrack.sim.make_default_calibration (rendered coverage closest "
                   "to the exact coverage)")  # fmt: skip
    save_calibration(replace(cal, colour_model=model, separation=separation, made=made), OUT, overwrite=True)
    return 0


COVERAGE_LIGHTS = (0.3, 1.0, 2.0)
"""Light scales at which the rendered coverage is compared with the exact one."""
COVERAGE_POSES = [(d, b) for d in (3.5, 4.0, 4.5) for b in (-10.0, 0.0, 10.0)]
"""(distance m, bearing deg) of the ball in that comparison: where the policy holds it."""


def rendered_and_exact_rows(light: float) -> tuple[list[np.ndarray], float]:
    """The 320 x 200 rendered frames at COVERAGE_POSES under `light`, and the ray-cast rows' total coverage."""
    import mujoco

    from snaketrack.sim.cameras import RayCastRowCamera, RenderedCamera
    from snaketrack.sim.scene import build_model

    model = build_model(scene=lit(SceneSpec(), light))
    data = mujoco.MjData(model)
    render, ray = RenderedCamera(model, 320, 200), RayCastRowCamera(model)
    frames, exact = [], 0.0
    try:
        for d, b in COVERAGE_POSES:
            data.mocap_pos[model.body("target").mocapid[0]] = target_positions([d], [b])[0]
            mujoco.mj_forward(model, data)
            frames.append(render.frame(data))
            exact += float(ray.frame(data).sum())
    finally:
        render.close()
    return frames, exact


def unbiased_saturation(fitted: ColourModel, calibration_frames: list[np.ndarray], step: int = 4):
    """(model, its separation on the calibration frames, the scan): the fitted model with the
    min_saturation, at or below the fitted one and still meeting the bar on the frames, whose rendered
    coverage is closest to the exact coverage (mean over COVERAGE_LIGHTS of the ratio of totals)."""
    hsvs = [hsv_of(f) for f in calibration_frames]
    result = fit_colour_model(calibration_frames)
    settings = FitSettings()
    lights = [rendered_and_exact_rows(light) for light in COVERAGE_LIGHTS]
    scan, best = [], None
    for sat in range(fitted.min_saturation, -1, -step):
        model = replace(fitted, min_saturation=sat)
        _, sep = score_model(model, calibration_frames, hsvs, result.detections, settings)
        bar = settings.search
        if sep.target_found < bar.target_share or sep.background_taken > bar.background_budget:
            break
        per_light = [
            sum(float(extract_target_row(f, model).sum()) for f in fr) / exact for fr, exact in lights
        ]
        ratio = float(np.mean(per_light))
        scan.append({"min_saturation": sat, "coverage_ratio": ratio, "per_light": per_light})
        if best is None or abs(ratio - 1) < abs(best[2] - 1):
            best = (model, sep, ratio)
    return best[0], best[1], scan


if __name__ == "__main__":
    sys.exit(main())
