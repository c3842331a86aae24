"""What each perception-randomization term does to the tracking figures, one term at a time.

Each run uses the ray-cast row with no physics randomization (nominal robot and world, the paper's
target speed) and exactly one term of :mod:`snaketrack.train.perception_noise` at the top of its training
range (``none``: no term), on the same random tracks at constant pace::

    python -m snaketrack.train.perception_terms --out reports/policy/perception_terms.md
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import tyro

from snaketrack import metrics
from snaketrack.hardware.robot_description import SnakeSpec
from snaketrack.policy_file import SHIPPED_POLICY
from snaketrack.task import TASK
from snaketrack.train.perception_noise import NO_PERCEPTION_NOISE, PerceptionRandomization
from snaketrack.train.randomization import DomainRandomization

SETTLE_STEPS = TASK.settle_steps
"""Steps left out of the mean distance: the start from rest."""


def nominal_world(perception: PerceptionRandomization, target_speed_m_s: float) -> DomainRandomization:
    """A randomization with the nominal robot and world (no physics, sensor, light or colour draws), the
    target at a constant `target_speed_m_s` (m/s), and `perception`'s ranges for the row."""
    friction = SnakeSpec().wheel_friction
    return DomainRandomization(
        wheel_friction=(friction, friction), module_mass_scale=(1, 1), actuator_gain_scale=(1, 1),
        force_limit_scale=(1, 1), joint_damping_scale=(1, 1), latency_steps=(0, 0), joint_pos_noise=0.0,
        joint_vel_noise=0.0, head_speed_noise=0.0, brightness_scale=(1, 1), colour_jitter=0.0,
        target_speed=(target_speed_m_s, target_speed_m_s), perception=perception,
    )  # fmt: skip


def one_term(name: str | None) -> DomainRandomization:
    """Nominal physics and world; perception: only the term `name` (None: none), at its training maximum."""
    perception = NO_PERCEPTION_NOISE
    if name is not None:
        hi = getattr(PerceptionRandomization(), name)[1]
        perception = replace(perception, **{name: (hi, hi)})
    return nominal_world(perception, TASK.target_speed_m_s)


def term_figures(make_controller, name: str | None, seeds, steps: int) -> dict:
    from snaketrack.train.evaluation import run_episode

    kept, ates, means, stds, errors = [], [], [], [], []
    for seed in seeds:
        tr = run_episode(make_controller(), "random", seed, "constant", steps, camera="raycast",
                         randomization=one_term(name))  # fmt: skip
        settled = tr.distance[SETTLE_STEPS:]
        kept.append(tr.steps == steps)
        ates.append(metrics.ate(tr.distance, tr.phi))
        means.append(float(settled.mean()) if settled.size else np.nan)
        stds.append(float(settled.std()) if settled.size else np.nan)
        errors.append(float(np.abs(tr.distance - TASK.desired_distance_m).mean()))
    return {"term": name or "none", "kept": int(sum(kept)), "runs": len(seeds), "ate": float(np.mean(ates)),
            "distance_mean_m": float(np.nanmean(means)), "distance_std_m": float(np.nanmean(stds)),
            "mean_abs_distance_error_m": float(np.mean(errors))}  # fmt: skip


def markdown(rows: list[dict], policy: str, seeds, steps: int) -> str:
    full = PerceptionRandomization()
    lines = [
        f"# Perception terms one at a time: {policy}",
        "",
        f"Ray-cast row, nominal physics, random tracks {seeds[0]}-{seeds[-1]} at constant pace, {steps} steps; "
        f"distance mean and std from step {SETTLE_STEPS} on (averaged over tracks). Each term at the top of its "
        "training range. Command: `python -m snaketrack.train.perception_terms`.",
        "",
        "| term (value) | kept to the end | mean distance (m) | std (m) | mean abs(d - 4 m) | ATE |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        value = "" if r["term"] == "none" else f" ({getattr(full, r['term'])[1]:g})"
        lines.append(
            f"| {r['term']}{value} | {r['kept']}/{r['runs']} | {r['distance_mean_m']:.2f} | "
            f"{r['distance_std_m']:.2f} | {r['mean_abs_distance_error_m']:.3f} | {r['ate']:.4f} |"
        )
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class TermsArgs:
    """Measure each perception term's effect on a policy's tracking."""

    policy: str = "default"
    """An exported .onnx policy, or 'default' (the shipped policy)."""
    seeds: tuple[int, ...] = (3001, 3002, 3003, 3004, 3005, 3006)
    steps: int = 1500
    out: Path | None = None


def main(argv: list[str] | None = None) -> int:
    from snaketrack.onnx_policy import OnnxPolicyController

    args = tyro.cli(TermsArgs, args=argv, description=__doc__)
    policy = SHIPPED_POLICY if args.policy == "default" else Path(args.policy)
    names = [None, *(f.name for f in fields(PerceptionRandomization))]
    rows = [term_figures(lambda: OnnxPolicyController(policy), n, args.seeds, args.steps) for n in names]
    text = markdown(rows, policy.name, args.seeds, args.steps)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
