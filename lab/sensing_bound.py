"""How much of the ATE is the camera's fault? The gait equation driven by the true distance and bearing.

The ATE (equation 2) multiplies the distance error by the bearing error. The head of a wheeled snake swings
with its gait, which keeps the bearing error near 10 degrees whatever the controller does (holding the head
joint still to steady it cut the forward speed from 0.45 to 0.10 m/s in this model), so the ATE falls
mostly with the distance error. This script measures what the distance error could be with perfect sensing:
the tuned gait equation's wave, with the speed loop fed the true distance and the steering fed the true
bearing (low-passed), for several gains; and, beside it, the error of the baseline's own distance estimate
from the red row (1-2 lit pixels at 4 m).

    python -m snaketrack.train.sensing_bound --out reports/policy/sensing_bound.md
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.controller import GaitEquationController, GaitParams, Sensed, serpentine_wave
from snaketrack.interface import PAPER_INTERFACE
from snaketrack.metrics import ate
from snaketrack.task import TASK


@dataclass(frozen=True)
class BoundConfig:
    """Seeds, length and gains of the perfect-sensing runs."""

    seeds: tuple[int, ...] = (11, 12, 13)
    """Random-track seeds (the baseline search's; never the test tracks)."""
    steps: int = 1500
    speed_gains: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)
    """Relative change of omega per metre of true distance error."""
    steer_gain: float = 1.0
    """Steering bias C (rad) per rad of true bearing error (low-passed, 0.2 per step)."""
    out: Path | None = None
    """Write the tables as Markdown here."""


def _env(track_seed: int, steps: int):
    from snaketrack.sim.tracks import PaceRule
    from snaketrack.train.env import EnvConfig, SnakeTrackingEnv

    return SnakeTrackingEnv(
        EnvConfig(track="random", track_seed=track_seed, pace=PaceRule(mode="constant"), max_steps=steps, camera="raycast")
    )  # fmt: skip


def _measures(distance: list[float], bearing: list[float]) -> dict:
    """ATE, mean |d - 4| (m), mean |bearing error| (deg) and steps of one run's (N,) distances and bearings."""
    d, b = np.asarray(distance), np.asarray(bearing)
    return {"ate": ate(d, b), "distance_error_m": float(np.abs(d - TASK.desired_distance_m).mean()),
            "bearing_error_deg": float(np.degrees(np.abs(b).mean())), "steps": int(d.size)}  # fmt: skip


def perfect_sensing_run(seed: int, steps: int, speed_gain: float, steer_gain: float) -> dict:
    """One run of the gait equation fed the true distance (m) and bearing (rad); its tracking measures."""
    p = GaitParams()
    env = _env(seed, steps)
    _, info = env.reset(seed=seed)
    phase, bearing_lp = 0.0, 0.0
    d, b = [], []
    for _ in range(steps):
        omega = float(
            np.clip(
                p.omega_nominal * (1 + speed_gain * (info["distance"] - TASK.desired_distance_m)),
                0.0,
                p.omega_max,
            )
        )
        bearing_lp += 0.2 * (info["bearing_error"] - bearing_lp)
        bias = float(np.clip(-steer_gain * bearing_lp, -p.steer_limit, p.steer_limit))
        phase += omega * PAPER_INTERFACE.control_period_s
        targets = serpentine_wave(p, phase, PAPER_INTERFACE.num_joints) + bias
        _, _, terminated, truncated, info = env.step(targets / PAPER_INTERFACE.action_scale)
        d.append(info["distance"])
        b.append(info["bearing_error"])
        if terminated or truncated:
            break
    env.close()
    return _measures(d, b)


def open_loop_speed(hold_head_joint: bool, steps: int = 200) -> tuple[float, float]:
    """The tuned gait at its nominal frequency, steering off, from rest on the line track: (mean head speed
    over the ground (m/s), std of the head's heading (deg)); with `hold_head_joint` joint 0 is held at 0."""
    p = GaitParams()
    env = _env(1, steps)
    _, info = env.reset(seed=1)
    start = np.asarray(info["head_xy"], float)
    headings = []
    for k in range(steps):
        phase = p.omega_nominal * (k + 1) * PAPER_INTERFACE.control_period_s
        targets = serpentine_wave(p, phase, PAPER_INTERFACE.num_joints)
        if hold_head_joint:
            targets[0] = 0.0
        _, _, _, _, info = env.step(targets / PAPER_INTERFACE.action_scale)
        headings.append(info["head_heading"])
    env.close()
    travelled = float(np.linalg.norm(np.asarray(info["head_xy"], float) - start))
    return travelled / (steps * PAPER_INTERFACE.control_period_s), float(np.degrees(np.std(headings)))


class _EstimateRecordingBaseline(GaitEquationController):
    """The tuned baseline on the ray-cast row, keeping the distance estimate (m, NaN without the target) of
    each act."""

    def reset(self) -> None:
        super().reset()
        self.estimates: list[float] = []

    def act(self, sensed: Sensed) -> np.ndarray:
        mask = sensed.mask(self.colour_model)
        seen = self.perceive(mask)
        self.estimates.append(np.nan if seen is None else self.estimate_distance(seen[1], mask.shape[0]))
        return super().act(sensed)


def baseline_estimate_error(seed: int, steps: int) -> dict:
    """The tuned baseline on one run: its measures, and the relative error of its row-based distance estimate."""
    from snaketrack.train.evaluation import run_episode

    ctrl = _EstimateRecordingBaseline(camera="raycast")
    tr = run_episode(ctrl, "random", seed, "constant", steps=steps, camera="raycast")
    # the estimate of act k sees the frame taken before step k, i.e. after step k - 1
    rel = np.asarray(ctrl.estimates[1 : tr.steps]) / tr.distance[:-1] - 1.0
    rel = rel[np.isfinite(rel)]
    return {
        **_measures(tr.distance, tr.bearing),
        "estimate_bias": float(rel.mean()),
        "estimate_std": float(rel.std()),
    }


def main(argv: list[str] | None = None) -> int:
    cfg = tyro.cli(BoundConfig, args=argv, description=__doc__)
    lines = [f"Random tracks {list(cfg.seeds)}, constant pace, {cfg.steps} steps; means over the seeds.", "",
             "| controller | ATE | mean \\|d - 4\\| (m) | mean bearing error (deg) |", "|---|---|---|---|"]  # fmt: skip
    base = [baseline_estimate_error(s, cfg.steps) for s in cfg.seeds]

    def row(name: str, runs: list[dict]) -> str:
        mean = {
            k: float(np.mean([r[k] for r in runs])) for k in ("ate", "distance_error_m", "bearing_error_deg")
        }
        return f"| {name} | {mean['ate']:.4f} | {mean['distance_error_m']:.3f} | {mean['bearing_error_deg']:.1f} |"

    lines.append(row("tuned baseline (red-row distance estimate)", base))
    for gain in cfg.speed_gains:
        runs = [perfect_sensing_run(s, cfg.steps, gain, cfg.steer_gain) for s in cfg.seeds]
        lines.append(row(f"same gait, true distance and bearing, speed gain {gain}", runs))
    bias = np.mean([r["estimate_bias"] for r in base])
    std = np.mean([r["estimate_std"] for r in base])
    lines += [
        "",
        f"The baseline's distance estimate from the red row: relative error {bias:+.3f} mean, {std:.3f} std.",
    ]
    (v_free, swing_free), (v_held, swing_held) = open_loop_speed(False), open_loop_speed(True)
    lines += ["", "Steadying the head instead (open-loop wave at the nominal frequency, 200 steps on the line track):",
              f"head joint free: {v_free:.2f} m/s, heading std {swing_free:.1f} deg; "
              f"head joint held at 0: {v_held:.2f} m/s, heading std {swing_held:.1f} deg."]  # fmt: skip
    text = "\n".join(lines)
    print(text)
    if cfg.out is not None:
        cfg.out.parent.mkdir(parents=True, exist_ok=True)
        cfg.out.write_text(
            "# The ATE with perfect sensing\n\n" + __doc__.split("\n\n")[1] + "\n\n" + text + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
