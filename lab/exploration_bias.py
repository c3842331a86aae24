"""Does the learned policy hang back because its exploration noise is what moves it?

The gait's speed rises steeply with its amplitude (0.05 m/s at 0.14 rad, 1.7 m/s at 0.56 rad), so noise
on the level action raises the mean speed (Jensen's inequality): a policy trained with its noise may, run
deterministically (its mean action, what export ships), go slower than the policy that was trained.

This script runs one saved checkpoint of a gait-interface run both ways on the same validation tracks
(constant pace, no randomization) and prints the mean distance and its std for each, so the two can be
set side by side. The sampled policy is seeded per run.

Usage::

    python lab/exploration_bias.py runs/learned/seed_1/learned/checkpoints/ppo_2750000_steps.zip
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from snaketrack.interface import GAIT_INTERFACE
from snaketrack.train.callbacks import tracking_figures, validation_env
from snaketrack.train.run_folder import vecnormalize_beside


@dataclass(frozen=True)
class Args:
    """Deterministic against sampled actions of one checkpoint."""

    model: tyro.conf.Positional[str]
    """A checkpoint .zip of a gait-interface run (its vecnormalize .pkl beside it)."""
    seeds: tuple[int, ...] = (2001, 2002, 2003)
    """Validation random-track seeds (never the test tracks)."""
    steps: int = 1200
    """Steps per run; the figures skip the first `settle` steps."""
    settle: int = 300
    """Steps left out of the figures: the start from rest."""


def run(env, model, norm, seed: int, deterministic: bool, steps: int, settle: int) -> dict:
    """One run's tracking figures after `settle` steps, and its mean level action (clipped to -1..1)."""
    import torch

    torch.manual_seed(seed)
    obs, _ = env.reset(seed=seed)
    distance, bearing, visible, level = [], [], [], []
    for _ in range(steps):
        action, _ = model.predict(norm.normalize_obs(obs), deterministic=deterministic)
        obs, _, term, trunc, info = env.step(action)
        distance.append(info["distance"])
        bearing.append(info["bearing_error"])
        visible.append(info["target_visible"])
        level.append(float(np.clip(action[0], -1, 1)))
        if term or trunc:
            break
    figures = tracking_figures(
        np.array(distance[settle:]), np.array(bearing[settle:]), np.array(visible[settle:], bool)
    )
    figures["mean_level"] = float(np.mean(level[settle:])) if len(level) > settle else float("nan")
    figures["steps"] = len(distance)
    return figures


def main(argv: list[str] | None = None) -> int:
    from stable_baselines3 import PPO

    args = tyro.cli(Args, args=argv, description=__doc__)
    model = PPO.load(args.model, device="cpu")
    with open(vecnormalize_beside(Path(args.model)), "rb") as f:
        norm = pickle.load(f)
    print(f"{args.model}: log_std {model.policy.log_std.detach().numpy().round(2).tolist()}")
    print("seed  mode           steps  distance (m)   |d-4| (m)  in view  mean level")
    for seed in args.seeds:
        for deterministic in (True, False):
            env = validation_env(seed, args.steps + 1, "kinematic", GAIT_INTERFACE)
            f = run(env, model, norm, seed, deterministic, args.steps, args.settle)
            env.close()
            mode = "deterministic" if deterministic else "sampled"
            print(
                f"{seed}  {mode:13s}  {f['steps']:5d}  {f['mean_distance_m']:5.2f} +- {f['distance_std_m']:.2f}"
                f"  {f['mean_distance_error_m']:9.2f}  {f['time_in_view']:6.0%}  {f['mean_level']:+.3f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
