"""Does the policy keep its distance whatever the light? The rendered camera under scaled lights.

The camera row is the target's coverage, decided per pixel by the calibrated colour classifier, so light
should not enter it: a dim ball is not a far one. This runs a controller with the rendered head camera
(render -> classify -> coverage, as on the robot) on one track at constant pace, with every light of the
scene scaled by each factor, and reports the mean distance after the first 300 steps, its std, the ATE
and whether the target stayed in view::

    python -m snaketrack.train.lighting --out reports/policy/lighting.md
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack import metrics
from snaketrack.policy_file import SHIPPED_POLICY
from snaketrack.sim.scene import SceneSpec, lit
from snaketrack.task import TASK

LIGHT_SCALES = (0.3, 0.5, 1.0, 1.5, 2.0)
"""Factors on all light strengths: the range the calibration and the perception tests cover."""
SETTLE_STEPS = TASK.settle_steps
"""Steps left out of the mean distance: the start from rest."""


def lighting_run(controller, scale: float, track: str, seed: int, steps: int, render_size) -> dict:
    """One run of `controller` with the rendered camera and the lights at `scale`: its tracking figures."""
    from snaketrack.train.evaluation import run_episode

    tr = run_episode(controller, track, seed, "constant", steps, camera="render", scene=lit(SceneSpec(), scale),
                     render_size=render_size)  # fmt: skip
    settled = tr.distance[SETTLE_STEPS:]
    return {
        "light_scale": scale,
        "steps": tr.steps,
        "kept_to_end": tr.steps == steps,
        "in_view": float(tr.visible.mean()),
        "distance_mean_m": float(settled.mean()) if settled.size else float("nan"),
        "distance_std_m": float(settled.std()) if settled.size else float("nan"),
        "ate": metrics.ate(tr.distance, tr.phi),
    }


def markdown(rows: list[dict], policy: str, track: str, seed: int, steps: int, render_size) -> str:
    lines = [
        f"# Kept distance under scaled lights: {policy}",
        "",
        f"Rendered head camera {render_size[0]}x{render_size[1]} through the shipped classifier, {track} track "
        f"seed {seed}, target at constant pace, {steps} steps; mean and std of the distance from step "
        f"{SETTLE_STEPS} on. Command: `python -m snaketrack.train.lighting`.",
        "",
        "| lights | kept to the end | in view | mean distance (m) | std (m) | ATE |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['light_scale']:.1f}x | {'yes' if r['kept_to_end'] else 'no'} | {r['in_view']:.0%} | "
            f"{r['distance_mean_m']:.2f} | {r['distance_std_m']:.2f} | {r['ate']:.4f} |"
        )
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class LightingArgs:
    """Run a policy with the rendered camera under scaled lights."""

    policy: str = "default"
    """An exported .onnx policy, or 'default' (the shipped policy)."""
    track: str = "random"
    seed: int = 3
    steps: int = 1500
    render_size: tuple[int, int] = (320, 200)
    """(width, height) of the rendered frame (px), 16:10 like the policy's grid."""
    out: Path | None = None
    """Write the table here (markdown) as well as printing it."""


def main(argv: list[str] | None = None) -> int:
    from snaketrack.onnx_policy import OnnxPolicyController

    args = tyro.cli(LightingArgs, args=argv, description=__doc__)
    policy = SHIPPED_POLICY if args.policy == "default" else Path(args.policy)
    rows = [
        lighting_run(OnnxPolicyController(policy), s, args.track, args.seed, args.steps, args.render_size)
        for s in LIGHT_SCALES
    ]
    text = markdown(rows, policy.name, args.track, args.seed, args.steps, args.render_size)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0 if all(np.isfinite(r["distance_mean_m"]) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
